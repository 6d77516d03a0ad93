#pragma once
/// @brief The camera options that `vscan scan` and `vscan eval --sequence` both take, and the
/// SequenceOptions they make; the trackers' camera options and their sequence's camera.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

#include "io/camera.hpp"
#include "io/sequence.hpp"

namespace vscan::cli {

struct CameraArgs {
    std::string intrinsics, camera;
    double depth_scale = 5000.0;

    /// Sets the camera fields of `so` (intrinsics parsed here: a bad value throws, naming it).
    void apply(SequenceOptions& so) const {
        so.depth_scale = depth_scale;
        so.camera = camera;
        if (!intrinsics.empty()) so.intrinsics = parse_intrinsics(intrinsics);
    }
    /// The options as given, for a command line to print (empty when all are defaults).
    [[nodiscard]] std::string command_line() const {
        std::string out;
        if (!intrinsics.empty()) out += " --intrinsics " + intrinsics;
        if (!camera.empty()) out += " --camera " + camera;
        if (depth_scale != 5000.0) {
            char buf[64];
            std::snprintf(buf, sizeof buf, " --depth-scale %g", depth_scale);
            out += buf;
        }
        return out;
    }
};

/// --intrinsics, --camera and --depth-scale; `prefix` opens each help text.
inline void add_camera_options(CLI::App* c, CameraArgs& a, const std::string& prefix = "") {
    c->add_option("--intrinsics", a.intrinsics,
                  prefix + "fx,fy,cx,cy[,width,height] (overrides --camera)");
    c->add_option("--camera", a.camera,
                  prefix + "Camera preset: " + camera_preset_names() +
                      " (default: detected from the directory name, else tum-fr1)");
    c->add_option("--depth-scale", a.depth_scale,
                  prefix + "Depth units per metre (TUM 5000, 7-Scenes 1000)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
}

/// A tracker's --intrinsics (default: SEQ/camera.txt, see sequence_intrinsics) and --depth-scale.
inline void add_tracker_camera_options(CLI::App* c, std::string& intrinsics, double& depth_scale) {
    c->add_option("--intrinsics", intrinsics,
                  "fx,fy,cx,cy[,width,height] (default: SEQ/camera.txt)");
    c->add_option("--depth-scale", depth_scale, "Depth units per metre")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
}

/// The camera of a tracker's sequence: `--intrinsics` when given, else `fx fy cx cy w h` from
/// SEQ/camera.txt (what `vscan synth-hand` and `vscan synth-face` write). Throws naming the
/// file or the sequence when neither gives a valid camera.
inline Intrinsics sequence_intrinsics(const std::string& sequence, const std::string& intrinsics) {
    if (!intrinsics.empty()) return parse_intrinsics(intrinsics);
    const auto K = read_camera_file((std::filesystem::path(sequence) / "camera.txt").string());
    if (!K)
        throw std::runtime_error("no intrinsics for '" + sequence +
                                 "': give --intrinsics fx,fy,cx,cy,w,h (or put `fx fy cx cy w h` "
                                 "in its camera.txt)");
    return *K;
}

}  // namespace vscan::cli
