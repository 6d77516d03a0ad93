#include "scanner/scan.hpp"

#include <sys/resource.h>

#include <chrono>
#include <filesystem>

#include <nlohmann/json.hpp>

#include "io/file_util.hpp"
#include "io/trajectory.hpp"

namespace vscan::scanner {
namespace {

using Clock = std::chrono::steady_clock;

nlohmann::json report_json(const ScanSummary& s, const ScanConfig& config,
                           const TumSequence& sequence) {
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
    j["seconds"] = s.seconds;
    j["fps"] = s.fps;
    nlohmann::json stages;
    for (int k = 0; k < kStageCount; ++k) stages[kStageNames[k]] = s.mean_ms[k];
    j["stages"] = stages;
    j["peak_rss_mb"] = s.peak_rss_mb;
    j["voxel_size"] = config.volume.voxel_size;
    j["truncation"] = config.volume.truncation;
    j["map"] = {{"backend", s.map_backend}, {"memory_mb", s.map_mb}};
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
    for (const auto& f : s.per_frame) {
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
        frames.push_back(fj);
    }
    j["per_frame"] = frames;
    return j;
}

}  // namespace

double peak_rss_mb() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return double(u.ru_maxrss) / 1024.0;  // Linux reports KiB
}

ScanSummary scan_sequence(const TumSequence& sequence, const ScanConfig& config,
                          const ScanOptions& options, const ProgressFn& progress) {
    ensure_writable_directory(options.output_dir);
    const std::filesystem::path out(options.output_dir);

    ScanSummary s;
    s.frames = sequence.size();
    s.warnings = sequence.warnings();  // list lines dropped or out of order, by file:line
    Scanner scanner(sequence.intrinsics(), config);
    std::array<size_t, kStageCount> stage_count{};

    const auto t_start = Clock::now();
    Prefetcher prefetcher(sequence);
    while (true) {
        const auto t_wait = Clock::now();
        auto item = prefetcher.next();
        const double decode_ms =
            std::chrono::duration<double, std::milli>(Clock::now() - t_wait).count();
        if (!item) break;
        if (!item->frame) {
            ++s.frames_skipped;
            s.warnings.push_back("frame " + std::to_string(item->index) +
                                 " skipped: " + item->error);
            continue;
        }
        FrameResult r = scanner.process(*item->frame);
        // The decode stage is the time the loop waited for the prefetcher: what decoding
        // costs end to end once it overlaps compute.
        r.ms[kDecode] = decode_ms;
        for (int k = 0; k < kStageCount; ++k)
            if (r.ms[k] > 0 || k == kDecode) s.mean_ms[k] += r.ms[k], ++stage_count[k];
        (r.tracked ? s.frames_tracked : s.frames_lost)++;
        if (r.recovered) ++s.frames_recovered;
        s.per_frame.push_back(r);
        if (progress) progress(r, s.per_frame.size() + s.frames_skipped, s.frames);
        if (options.stop && options.stop->load()) {
            s.interrupted = true;
            prefetcher.stop();
            break;
        }
    }
    // Nothing decoded: empty outputs would look like a result. The last warning names a file.
    if (s.per_frame.empty() && !s.interrupted) {
        throw std::runtime_error("no frame of '" + sequence.directory() + "' could be decoded (" +
                                 std::to_string(s.frames_skipped) + " skipped); last: " +
                                 (s.warnings.empty() ? std::string("-") : s.warnings.back()));
    }
    s.seconds = std::chrono::duration<double>(Clock::now() - t_start).count();
    const size_t processed = s.per_frame.size();
    s.fps = s.seconds > 0 ? double(processed) / s.seconds : 0;
    for (int k = 0; k < kStageCount; ++k)
        if (stage_count[k]) s.mean_ms[k] /= double(stage_count[k]);

    write_trajectory((out / "trajectory.txt").string(), scanner.trajectory());
    MapExportOptions mo;
    mo.output_dir = options.output_dir;
    mo.mesh_min_weight = options.mesh_min_weight;
    mo.write_map = options.write_map;
    mo.write_mesh = options.write_mesh;
    const MapExportResult exported = scanner.map().export_to(mo);
    s.mesh_vertices = exported.mesh_vertices;
    s.mesh_faces = exported.mesh_faces;
    const MapStatistics stats = scanner.map().statistics();
    s.map_backend = stats.backend;
    (config.map == MapKind::kTsdf ? s.map_leaves : s.map_surfels) = stats.elements;
    s.map_mb = double(stats.memory_bytes) / (1024.0 * 1024.0);
    s.peak_rss_mb = peak_rss_mb();
    write_file_atomically((out / "report.json").string(),
                          report_json(s, config, sequence).dump(2) + "\n");
    return s;
}

}  // namespace vscan::scanner
