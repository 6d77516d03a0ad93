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
    /// Every this many frames (0: never) the scan writes OUT/checkpoint.vscan atomically: the
    /// map, the tracking state and the results so far. An interrupted scan writes one too; a
    /// scan that completes removes it.
    int checkpoint_every = 0;
    /// Continue from OUT/checkpoint.vscan instead of starting over. The sequence and every
    /// setting that changes the result must be those of the checkpointed run (checked, the
    /// first difference is named); the scan is deterministic, so the trajectory is the one an
    /// uninterrupted run gives.
    bool resume = false;
    /// A bound on the map's own memory, MiB (0: none). When the map outgrows it, the scan warns
    /// and the map stops growing: later frames are still tracked and update the surface already
    /// mapped, but new surface is not added. The frame that crosses the bound may exceed it by
    /// its own allocation.
    double max_map_mb = 0;
    /// Called with every warning as it happens (they are also in ScanSummary::warnings).
    std::function<void(const std::string&)> on_warning;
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
    double peak_rss_mb = 0;                     ///< the whole run's peak resident memory, MiB
    double peak_rss_scan_mb = 0;  ///< the peak before the mesh and map export: the frames' part
    std::string map_backend;      ///< "tsdf" or "surfels"
    size_t map_leaves = 0;        ///< TSDF backend: allocated 8^3 leaves
    size_t map_surfels = 0;       ///< surfel backend: live surfels
    double map_mb = 0;            ///< the map's own memory
    size_t mesh_vertices = 0, mesh_faces = 0;
    std::vector<FrameResult> per_frame;
    std::vector<std::string> warnings;  ///< skipped frames, with the reason
    size_t resumed_at = 0;              ///< frames taken from the checkpoint (0: a fresh scan)
    size_t checkpoints_written = 0;
    double checkpoint_ms = 0;          ///< mean time to write one
    int growth_stopped_at_frame = -1;  ///< frame index at which max_map_mb stopped the map
};

/// The file a scan's checkpoints go to, in its output directory.
inline constexpr const char* kCheckpointFile = "checkpoint.vscan";

/// Called after every frame (for a progress display).
using ProgressFn = std::function<void(const FrameResult&, size_t done, size_t total)>;

/// Runs the scanner over the sequence and writes every output atomically into
/// options.output_dir: trajectory.txt (TUM), mesh.ply, mesh.glb, report.json, and the map's
/// native files: map.vdb (TSDF backend) or surfels.ply + surfels.glb (surfel backend).
/// Where the sequence's colour is not registered to its depth (TumSequence::color_registered),
/// config.icp.color_weight is taken as 0: tracking is geometric (report.json says so).
ScanSummary scan_sequence(const TumSequence& sequence, const ScanConfig& config,
                          const ScanOptions& options, const ProgressFn& progress = {});

/// Peak resident set size of this process, MiB.
double peak_rss_mb();

}  // namespace vscan::scanner
