#pragma once
/// @brief Recorded RGB-D sequences in TUM layout, and a prefetcher that decodes ahead.
#include <istream>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "io/camera.hpp"
#include "io/image.hpp"
#include "io/trajectory.hpp"

namespace vscan {

struct Frame {
    int index = 0;         ///< position in the sequence (after association)
    double timestamp = 0;  ///< depth timestamp, seconds
    DepthImage depth;      ///< metres; 0 = invalid
    ColorImage color;      ///< RGB; may be empty when the sequence has no colour
};

struct SequenceOptions {
    double depth_scale = 5000.0;           ///< raw units per metre (TUM 5000, 7-Scenes 1000)
    std::optional<Intrinsics> intrinsics;  ///< overrides the preset / detection
    std::string camera;                    ///< preset name; empty = detect, else tum-fr1 default
    int first_frame = 0;
    int max_frames = -1;                ///< -1 = all
    double max_time_difference = 0.02;  ///< rgb/depth association
};

struct FrameEntry {
    double depth_timestamp = 0, rgb_timestamp = 0;
    std::string depth_path, rgb_path;  ///< absolute or relative to the sequence directory
};

/// One line of a TUM file list (rgb.txt / depth.txt): `timestamp filename`.
struct StampedFile {
    double timestamp = 0;
    std::string path;
    size_t line = 0;  ///< 1-based line number in the list
};

/// Parses a TUM file list (`timestamp filename` per line; '#' comments and blank lines are
/// skipped) in file order. `name` names the list in errors: throws std::runtime_error
/// "name:line: ..." for a line with another number of fields or a stamp that is not a finite
/// number.
[[nodiscard]] std::vector<StampedFile> parse_file_list(std::istream& in, const std::string& name);
/// Parses associations.txt (`t_rgb rgb_file t_depth depth_file`, or `depth rgb` recognised by
/// the paths) in file order; errors as parse_file_list.
[[nodiscard]] std::vector<FrameEntry> parse_associations(std::istream& in, const std::string& name);

/// A TUM-format sequence: uses associations.txt when present (`t_rgb rgb_file t_depth
/// depth_file`; a file written as `depth rgb` is recognised by its paths), else associates
/// rgb.txt and depth.txt as associate.py does (no rgb.txt, or one without entries, gives a
/// depth-only sequence with empty colour). camera_name() is "custom" (options.intrinsics), the
/// preset name (options.camera), "<preset> (detected)" (directory name) or "tum-fr1 (default)".
/// first_frame / max_frames select a range; Frame::index counts from the first selected frame.
/// groundtruth.txt is loaded when present. Throws std::runtime_error naming the directory, file
/// or line on bad input (missing directory or list files, garbage lines, no matching stamps).
/// Tolerated problems of the lists become warnings() naming file and line: a line repeating an
/// earlier timestamp is dropped (the first wins); stamps out of time order are reported (the
/// rgb / depth lists are associated in time order anyway; associations.txt is used in file
/// order).
class TumSequence {
  public:
    TumSequence(const std::string& directory, const SequenceOptions& options = {});

    [[nodiscard]] size_t size() const { return entries_.size(); }
    /// The camera as the pipeline uses it: focal lengths positive (see axis_signs()).
    [[nodiscard]] const Intrinsics& intrinsics() const { return intrinsics_; }
    /// (sign fx, sign fy, 1) of the stated camera: where an axis is flipped (ICL-NUIM's y), the
    /// pipeline's frame is S = diag(signs) times the dataset's, and its poses and points are
    /// converted back with conjugate_by_axes / S x on output.
    [[nodiscard]] const Eigen::Vector3d& axis_signs() const { return axis_signs_; }
    [[nodiscard]] const std::string& camera_name() const { return camera_name_; }
    /// Colour registered to depth, by the camera (camera_color_registered; custom: true).
    [[nodiscard]] bool color_registered() const { return color_registered_; }
    [[nodiscard]] const std::string& directory() const { return directory_; }
    [[nodiscard]] const Trajectory& groundtruth() const { return groundtruth_; }
    [[nodiscard]] const std::vector<FrameEntry>& entries() const { return entries_; }
    /// What was tolerated while reading the lists ("file:line: ..."), for the scan report.
    [[nodiscard]] const std::vector<std::string>& warnings() const { return warnings_; }

    /// Decodes frame i. Throws std::runtime_error naming the file when an image is missing,
    /// empty, corrupt, of the wrong size or pixel type (depth must be 16-bit single channel);
    /// a PNG whose header declares another size than the camera's is refused before decoding.
    /// 0 and 65535 are invalid depth.
    [[nodiscard]] Frame load(size_t i) const;
    /// The depth image of frame i alone (metres), checked as load() checks it.
    [[nodiscard]] DepthImage load_depth(size_t i) const;

  private:
    std::string directory_;
    SequenceOptions options_;
    Intrinsics intrinsics_;
    Eigen::Vector3d axis_signs_ = Eigen::Vector3d::Ones();
    std::string camera_name_;
    bool color_registered_ = true;
    std::vector<FrameEntry> entries_;
    Trajectory groundtruth_;
    std::vector<std::string> warnings_;
};

/// Decodes frames ahead of the consumer on a background thread (bounded queue), so I/O
/// overlaps compute. A frame that fails to decode is reported, not fatal. The sequence must
/// outlive the prefetcher; next() is for one consumer thread. After stop(), next() returns
/// std::nullopt.
class Prefetcher {
  public:
    struct Item {
        std::optional<Frame> frame;  ///< empty when decoding failed
        size_t index = 0;
        std::string error;  ///< why decoding failed
    };
    /// Decodes frames first, first + 1, ... of the sequence (first > 0: a resumed scan).
    Prefetcher(const TumSequence& sequence, size_t queue_depth = 4, size_t first = 0);
    ~Prefetcher();
    /// Next item in order; std::nullopt at the end of the sequence.
    std::optional<Item> next();
    /// Stops the background thread early (also done by the destructor).
    void stop();

  private:
    struct State;
    std::unique_ptr<State> state_;
};

/// Writes a TUM-format sequence (rgb/ and depth/ as PNG at `depth_scale`, rgb.txt, depth.txt)
/// — used by the synthetic generators. `write_frame` may be called from one thread at a time.
/// Images are named by the stamp with 6 decimals; an empty colour image writes depth only (a
/// sequence without colour has no rgb/ and no rgb.txt); depth that is invalid or does not fit
/// in 16 bits at `depth_scale` is written as 0.
class TumSequenceWriter {
  public:
    TumSequenceWriter(const std::string& directory, double depth_scale = 5000.0);
    /// Returns the frame's file name ("<stamp>.png", in depth/ and rgb/), for files a caller
    /// keeps beside them (the hand sequences' mask/).
    std::string write_frame(double timestamp, const DepthImage& depth, const ColorImage& color);
    /// Writes depth.txt, rgb.txt when there is colour, and groundtruth.txt when given,
    /// atomically.
    void finish(const Trajectory& groundtruth = {});

  private:
    std::string directory_;
    double depth_scale_;
    std::vector<std::pair<double, std::string>> rgb_, depth_;
};

}  // namespace vscan
