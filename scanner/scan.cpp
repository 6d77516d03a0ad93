#include "scanner/scan.hpp"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "io/binary.hpp"
#include "io/file_util.hpp"
#include "io/trajectory.hpp"
#include "scanner/config_json.hpp"

namespace vscan::scanner {
namespace {

using Clock = std::chrono::steady_clock;

nlohmann::json frame_json(const FrameResult& f) {
    nlohmann::json ms;
    for (int k = 0; k < kStageCount; ++k) ms[kStageNames[k]] = f.ms[k];
    nlohmann::json fj = {{"index", f.index},
                         {"timestamp", f.timestamp},
                         {"tracked", f.tracked},
                         {"iterations", f.icp.iterations},
                         {"inlier_ratio", f.icp.inlier_ratio},
                         {"rmse", f.icp.rmse},
                         {"min_eigenvalue", f.icp.min_eigenvalue},
                         {"ms", ms}};
    if (!f.tracked) fj["lost_reason"] = f.lost_reason;
    if (f.recovered) fj["recovered"] = true;
    return fj;
}

/// Inverse of frame_json (what a checkpoint keeps of the frames done).
FrameResult frame_from_json(const nlohmann::json& fj) {
    FrameResult f;
    f.index = fj.at("index").get<int>();
    f.timestamp = fj.at("timestamp").get<double>();
    f.tracked = fj.at("tracked").get<bool>();
    f.icp.iterations = fj.at("iterations").get<int>();
    f.icp.inlier_ratio = fj.at("inlier_ratio").get<double>();
    f.icp.rmse = fj.at("rmse").get<double>();
    f.icp.min_eigenvalue = fj.at("min_eigenvalue").get<double>();
    for (int k = 0; k < kStageCount; ++k) f.ms[k] = fj.at("ms").at(kStageNames[k]).get<double>();
    f.lost_reason = fj.value("lost_reason", std::string());
    f.recovered = fj.value("recovered", false);
    return f;
}

/// What a checkpoint must agree on with the run that resumes it: the frames and the whole
/// configuration (every setting, as the Scanner uses it).
nlohmann::json fingerprint(const TumSequence& sequence, const ScanConfig& c) {
    const auto& K = sequence.intrinsics();
    const auto& e = sequence.entries();
    return {{"sequence", std::filesystem::weakly_canonical(sequence.directory()).string()},
            {"frames", sequence.size()},
            {"first_stamp", e.empty() ? 0.0 : e.front().depth_timestamp},
            {"last_stamp", e.empty() ? 0.0 : e.back().depth_timestamp},
            {"intrinsics", {K.fx, K.fy, K.cx, K.cy, K.width, K.height}},
            {"config", to_json(c)}};
}

constexpr char kCheckpointMagic[] = "VSCANCKPT1\n";
constexpr char kCheckpointEnd[] = "VSCANEND";

/// OUT/checkpoint.vscan: magic, the JSON meta (fingerprint, position, results so far), the
/// scanner's binary state (tracking + map), an end marker that shows the file is complete.
void write_checkpoint(const std::string& path, const nlohmann::json& meta, const Scanner& scanner) {
    write_atomically(path, [&](const std::string& tmp) {
        std::ofstream os(tmp, std::ios::binary | std::ios::trunc);
        if (!os) throw std::runtime_error("cannot open '" + tmp + "' for writing");
        binary::Writer w(os);
        os.write(kCheckpointMagic, sizeof kCheckpointMagic - 1);
        w.string(meta.dump());
        scanner.save_state(os);
        os.write(kCheckpointEnd, sizeof kCheckpointEnd - 1);
        os.close();
        if (!os) throw std::runtime_error("error while writing '" + tmp + "'");
    });
}

/// Reads a checkpoint into `scanner`; returns its meta. Throws std::runtime_error naming the
/// file when it is missing, truncated, of another version or another run.
nlohmann::json read_checkpoint(const std::string& path, Scanner& scanner,
                               const nlohmann::json& expected) {
    std::ifstream is(path, std::ios::binary);
    if (!is)
        throw std::runtime_error("cannot resume: no checkpoint '" + path +
                                 "' (a scan writes one with --checkpoint-every N, or when "
                                 "interrupted; a completed scan removes it)");
    try {
        char magic[sizeof kCheckpointMagic - 1];
        is.read(magic, sizeof magic);
        if (!is || std::string(magic, sizeof magic) != kCheckpointMagic)
            throw std::runtime_error("not a vscan checkpoint (or of another version)");
        binary::Reader r(is, "checkpoint");
        std::string text;
        r.string(text, "meta");
        const nlohmann::json meta = nlohmann::json::parse(text);
        const nlohmann::json& fp = meta.at("fingerprint");
        const std::string key = first_difference(expected, fp);
        if (!key.empty()) {
            std::string pointer = "/" + key;  // "config.icp.color_weight" as a JSON pointer
            std::replace(pointer.begin(), pointer.end(), '.', '/');
            const nlohmann::json::json_pointer ptr(pointer);
            const auto at = [&](const nlohmann::json& j) {
                return j.contains(ptr) ? j.at(ptr).dump() : std::string("?");
            };
            throw std::runtime_error("it was made with " + key + " = " + at(fp) +
                                     ", this run has " + key + " = " + at(expected));
        }
        scanner.load_state(is);
        char end[sizeof kCheckpointEnd - 1];
        is.read(end, sizeof end);
        if (!is || std::string(end, sizeof end) != kCheckpointEnd)
            throw std::runtime_error("truncated (no end marker)");
        return meta;
    } catch (const std::exception& e) {
        throw std::runtime_error("cannot resume from '" + path + "': " + e.what());
    }
}

/// Every file a scan writes into its output directory.
constexpr std::array<const char*, 8> kOutputFiles = {
    "trajectory.txt", "mesh.ply",    "mesh.glb",    "map.vdb",
    "surfels.ply",    "surfels.glb", "report.json", kCheckpointFile};

nlohmann::json report_json(const ScanSummary& s, const ScanConfig& config,
                           const TumSequence& sequence, const ScanOptions& options) {
    nlohmann::json j;
    j["sequence"] = sequence.directory();
    j["camera"] = sequence.camera_name();
    const auto& K = sequence.intrinsics();
    j["intrinsics"] = {{"fx", K.fx}, {"fy", K.fy},       {"cx", K.cx},
                       {"cy", K.cy}, {"width", K.width}, {"height", K.height}};
    j["frames"] = s.frames;
    j["frames_tracked"] = s.frames_tracked;
    j["frames_lost"] = s.frames_lost;
    j["frames_recovered"] = s.frames_recovered;
    j["frames_skipped"] = s.frames_skipped;
    j["frames_processed"] = s.per_frame.size();
    j["interrupted"] = s.interrupted;
    j["resumed_at"] = s.resumed_at;
    j["checkpoints"] = {{"written", s.checkpoints_written}, {"mean_ms", s.checkpoint_ms}};
    j["seconds"] = s.seconds;
    j["fps"] = s.fps;
    nlohmann::json stages;
    for (int k = 0; k < kStageCount; ++k) stages[kStageNames[k]] = s.mean_ms[k];
    j["stages"] = stages;
    j["peak_rss_mb"] = s.peak_rss_mb;
    j["peak_rss_scan_mb"] = s.peak_rss_scan_mb;
    j["voxel_size"] = config.volume.voxel_size;
    j["color_weight"] = config.icp.color_weight;  // as used: 0 where colour is unregistered
    j["noise_weighting"] = config.icp.noise_weighting;
    j["truncation"] = config.volume.truncation;
    j["config"] = to_json(config);  // every setting, as the Scanner used it
    j["map"] = {{"backend", s.map_backend}, {"memory_mb", s.map_mb}};
    if (options.max_map_mb > 0) j["map"]["limit_mb"] = options.max_map_mb;
    if (s.growth_stopped_at_frame >= 0)
        j["map"]["growth_stopped_at_frame"] = s.growth_stopped_at_frame;
    if (config.map == MapKind::kTsdf)
        j["map"]["leaves"] = s.map_leaves;
    else
        j["map"]["surfels"] = s.map_surfels;
    j["mesh"] = {{"vertices", s.mesh_vertices}, {"faces", s.mesh_faces}};
    j["warnings"] = s.warnings;
    // Runs of consecutive lost frames, as [first index, last index].
    nlohmann::json lost = nlohmann::json::array();
    for (size_t k = 0; k < s.per_frame.size(); ++k) {
        if (s.per_frame[k].tracked) continue;
        size_t e = k;
        while (e + 1 < s.per_frame.size() && !s.per_frame[e + 1].tracked) ++e;
        lost.push_back({s.per_frame[k].index, s.per_frame[e].index});
        k = e;
    }
    j["lost_intervals"] = lost;
    nlohmann::json frames = nlohmann::json::array();
    for (const auto& f : s.per_frame) frames.push_back(frame_json(f));
    j["per_frame"] = frames;
    return j;
}

}  // namespace

double peak_rss_mb() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return double(u.ru_maxrss) / 1024.0;  // Linux reports KiB
}

ScanSummary scan_sequence(const TumSequence& sequence, const ScanConfig& requested,
                          const ScanOptions& options, const ProgressFn& progress) {
    ensure_writable_directory(options.output_dir);
    // The photometric term compares each depth pixel with the colour at the same pixel: where
    // the camera's colour is not registered to its depth (7-Scenes), it would track the
    // misregistration, so tracking there is geometric (docs/SCANNER.md).
    ScanConfig config = requested;
    const bool photometric_off = !sequence.color_registered() && config.icp.color_weight > 0;
    if (photometric_off) config.icp.color_weight = 0;
    const std::filesystem::path out(options.output_dir);
    const std::string checkpoint_path = (out / kCheckpointFile).string();

    ScanSummary s;
    s.frames = sequence.size();
    auto warn = [&](const std::string& message) {
        s.warnings.push_back(message);
        if (options.on_warning) options.on_warning(message);
    };
    // Said only when the weight was asked for: by default the term is simply off there.
    if (photometric_off && requested.icp.color_weight != ScanConfig{}.icp.color_weight) {
        char weight[32];
        std::snprintf(weight, sizeof weight, "%g", double(requested.icp.color_weight));
        warn("camera " + sequence.camera_name() +
             ": colour is not registered to depth; tracking is geometric (--color-weight " +
             weight + " ignored)");
    }
    Scanner scanner(sequence.intrinsics(), config);
    std::array<size_t, kStageCount> stage_count{};
    // One frame done: counts, stage sums (means at the end) and the per-frame record.
    auto add_frame = [&](const FrameResult& r) {
        for (int k = 0; k < kStageCount; ++k)
            if (r.ms[k] > 0 || k == kDecode) s.mean_ms[k] += r.ms[k], ++stage_count[k];
        (r.tracked ? s.frames_tracked : s.frames_lost)++;
        if (r.recovered) ++s.frames_recovered;
        s.per_frame.push_back(r);
    };
    double seconds_before = 0;  // of the checkpointed run
    size_t next = 0;            // sequence position of the next frame
    const nlohmann::json expected = fingerprint(sequence, scanner.config());

    if (options.resume) {
        const nlohmann::json meta = read_checkpoint(checkpoint_path, scanner, expected);
        const nlohmann::json& m = meta.at("summary");
        next = meta.at("next").get<size_t>();
        s.frames_skipped = m.at("frames_skipped");
        s.warnings = m.at("warnings").get<std::vector<std::string>>();
        s.growth_stopped_at_frame = m.at("growth_stopped_at_frame");
        seconds_before = m.at("seconds");
        // Counts and stage sums follow from the frames done.
        for (const auto& fj : m.at("per_frame")) add_frame(frame_from_json(fj));
        if (s.growth_stopped_at_frame >= 0) scanner.map().set_growth(false);
        s.resumed_at = next;
    } else {
        // A new scan replaces an earlier run's results rather than mixing with them (a surfel
        // run must not leave a TSDF run's map.vdb behind): say so, then remove them.
        std::string removed;
        for (const char* name : kOutputFiles) {
            std::error_code ec;
            if (std::filesystem::remove(out / name, ec)) removed += std::string(" ") + name;
        }
        // List lines dropped or out of order, by file:line.
        for (const std::string& w : sequence.warnings()) warn(w);
        if (!removed.empty())
            warn("'" + options.output_dir + "' held an earlier run's results, removed:" + removed);
    }

    auto save_checkpoint = [&](double seconds_now) {
        const auto t0 = Clock::now();
        nlohmann::json m;
        m["frames_skipped"] = s.frames_skipped;
        m["warnings"] = s.warnings;
        m["growth_stopped_at_frame"] = s.growth_stopped_at_frame;
        m["seconds"] = seconds_now;
        nlohmann::json frames = nlohmann::json::array();
        for (const auto& f : s.per_frame) frames.push_back(frame_json(f));
        m["per_frame"] = frames;
        const nlohmann::json meta = {
            {"version", 1}, {"fingerprint", expected}, {"next", next}, {"summary", m}};
        write_checkpoint(checkpoint_path, meta, scanner);
        s.checkpoint_ms += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        ++s.checkpoints_written;
    };

    const auto t_start = Clock::now();
    auto seconds_now = [&] {
        return seconds_before + std::chrono::duration<double>(Clock::now() - t_start).count();
    };
    Prefetcher prefetcher(sequence, 4, next);
    while (true) {
        const auto t_wait = Clock::now();
        auto item = prefetcher.next();
        const double decode_ms =
            std::chrono::duration<double, std::milli>(Clock::now() - t_wait).count();
        if (!item) break;
        next = item->index + 1;
        if (!item->frame) {
            ++s.frames_skipped;
            warn("frame " + std::to_string(item->index) + " skipped: " + item->error);
            continue;
        }
        FrameResult r = scanner.process(*item->frame);
        // The decode stage is the time the loop waited for the prefetcher: what decoding
        // costs end to end once it overlaps compute.
        r.ms[kDecode] = decode_ms;
        add_frame(r);
        if (options.max_map_mb > 0 && r.tracked && scanner.map().growth()) {
            const double mb = double(scanner.map().statistics().memory_bytes) / (1024.0 * 1024.0);
            if (mb > options.max_map_mb) {
                scanner.map().set_growth(false);
                s.growth_stopped_at_frame = r.index;
                char buf[320];
                std::snprintf(buf, sizeof buf,
                              "map memory %.1f MiB exceeds the limit of %.1f MiB at frame %d: the "
                              "map stops growing (frames are still tracked and update the surface "
                              "mapped so far; new surface is not added)",
                              mb, options.max_map_mb, r.index);
                warn(buf);
            }
        }
        const size_t done = s.per_frame.size() + s.frames_skipped;
        if (progress) progress(r, done, s.frames);
        if (options.stop && options.stop->load()) {
            s.interrupted = true;
            prefetcher.stop();
            break;
        }
        if (options.checkpoint_every > 0 && done % size_t(options.checkpoint_every) == 0 &&
            next < sequence.size())
            save_checkpoint(seconds_now());
    }
    // Nothing decoded: empty outputs would look like a result. The last warning names a file.
    if (s.per_frame.empty() && !s.interrupted) {
        throw std::runtime_error("no frame of '" + sequence.directory() + "' could be decoded (" +
                                 std::to_string(s.frames_skipped) + " skipped); last: " +
                                 (s.warnings.empty() ? std::string("-") : s.warnings.back()));
    }
    s.seconds = seconds_now();
    // An interrupted scan keeps its work: the next run can --resume from here.
    if (s.interrupted && !s.per_frame.empty()) save_checkpoint(s.seconds);
    if (s.checkpoints_written) s.checkpoint_ms /= double(s.checkpoints_written);
    const size_t processed = s.per_frame.size();
    s.fps = s.seconds > 0 ? double(processed) / s.seconds : 0;
    for (int k = 0; k < kStageCount; ++k)
        if (stage_count[k]) s.mean_ms[k] /= double(stage_count[k]);

    // Outputs in the dataset's own camera frame (a negative focal length flips an axis).
    const Eigen::Vector3d signs = sequence.axis_signs();
    Trajectory trajectory = scanner.trajectory();
    if (signs != Eigen::Vector3d::Ones())
        for (auto& p : trajectory) p.T_world_camera = conjugate_by_axes(p.T_world_camera, signs);
    write_trajectory((out / "trajectory.txt").string(), trajectory);
    MapExportOptions mo;
    for (int k = 0; k < 3; ++k) mo.axis_signs[k] = float(signs[k]);
    mo.output_dir = options.output_dir;
    mo.mesh_min_weight = options.mesh_min_weight;
    mo.write_map = options.write_map;
    mo.write_mesh = options.write_mesh;
    // The peak so far is the scan's own (map, frames, prediction); what the export adds on top
    // (marching cubes' arrays, the glTF buffer) shows as peak_rss_mb - peak_rss_scan_mb.
    s.peak_rss_scan_mb = peak_rss_mb();
    const MapExportResult exported = scanner.map().export_to(mo);
    s.mesh_vertices = exported.mesh_vertices;
    s.mesh_faces = exported.mesh_faces;
    const MapStatistics stats = scanner.map().statistics();
    s.map_backend = stats.backend;
    (config.map == MapKind::kTsdf ? s.map_leaves : s.map_surfels) = stats.elements;
    s.map_mb = double(stats.memory_bytes) / (1024.0 * 1024.0);
    s.peak_rss_mb = peak_rss_mb();
    write_file_atomically((out / "report.json").string(),
                          report_json(s, scanner.config(), sequence, options).dump(2) + "\n");
    // The outputs now hold every frame: a checkpoint would only resume a finished scan.
    if (!s.interrupted) {
        std::error_code ec;
        std::filesystem::remove(checkpoint_path, ec);
    }
    return s;
}

}  // namespace vscan::scanner
