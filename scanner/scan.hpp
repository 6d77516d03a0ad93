#pragma once
/// @brief Scanning a whole recorded sequence: the frame loop over a prefetching reader, the
/// outputs (trajectory, mesh, map, report) and the summary.
#include <atomic>
#include <functional>
#include <string>
#include <vector>

#include "io/sequence.hpp"
#include "scanner/scanner.hpp"

namespace vscan::scanner {

struct ScanOptions {
    std::string output_dir;        ///< created when missing
    float mesh_min_weight = 2.0f;  ///< marching cubes drops surface seen fewer times
    bool write_map = true;         ///< map.vdb
    bool write_mesh = true;        ///< mesh.ply + mesh.glb
    /// Checked after every frame: when it becomes true the scan stops and writes every output
    /// for the frames done so far (the report says "interrupted": true).
    const std::atomic<bool>* stop = nullptr;
};

struct ScanSummary {
    size_t frames = 0;            ///< frames in the (range of the) sequence
    size_t frames_tracked = 0;    ///< tracked and fused
    size_t frames_lost = 0;       ///< tracking rejected, not fused
    size_t frames_recovered = 0;  ///< of the tracked, those the recovery search saved
    size_t frames_skipped = 0;    ///< could not be decoded
    bool interrupted = false;     ///< stopped early by ScanOptions::stop
    double seconds = 0, fps = 0;
    std::array<double, kStageCount> mean_ms{};  ///< per stage, over the frames that ran it
    double peak_rss_mb = 0;
    std::string map_backend;  ///< "tsdf" or "surfels"
    size_t map_leaves = 0;    ///< TSDF backend: allocated 8^3 leaves
    size_t map_surfels = 0;   ///< surfel backend: live surfels
    double map_mb = 0;        ///< the map's own memory
    size_t mesh_vertices = 0, mesh_faces = 0;
    std::vector<FrameResult> per_frame;
    std::vector<std::string> warnings;  ///< skipped frames, with the reason
};

/// Called after every frame (for a progress display).
using ProgressFn = std::function<void(const FrameResult&, size_t done, size_t total)>;

/// Runs the scanner over the sequence and writes every output atomically into
/// options.output_dir: trajectory.txt (TUM), mesh.ply, mesh.glb, report.json, and the map's
/// native files: map.vdb (TSDF backend) or surfels.ply + surfels.glb (surfel backend).
ScanSummary scan_sequence(const TumSequence& sequence, const ScanConfig& config,
                          const ScanOptions& options, const ProgressFn& progress = {});

/// Peak resident set size of this process, MiB.
double peak_rss_mb();

}  // namespace vscan::scanner
