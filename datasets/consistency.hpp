#pragma once
/// @brief Ground-truth-free check of a trajectory: how well it lays the recorded depth images
/// on top of one another. Depth image j is reprojected into frame i with the poses, and the
/// depth it predicts there is compared with the depth that frame i measured. A right relative
/// pose leaves the sensor noise; a wrong one adds its error. This scores an estimate where the
/// ground truth is missing, or is itself a tracker's output (7-Scenes' poses are KinectFusion's)
/// and may be less accurate than the estimate.
#include <cstddef>
#include <functional>
#include <optional>
#include <stdexcept>
#include <vector>

#include <Eigen/Geometry>

#include "io/camera.hpp"
#include "io/image.hpp"
#include "io/sequence.hpp"
#include "io/trajectory.hpp"

namespace vscan::eval {

struct ConsistencyConfig {
    std::vector<int> gaps{10, 30, 100};  ///< frames between the two images of a pair
    int stride = 25;            ///< frames between the first images of successive pairs of a gap
    double overlap = 0.10;      ///< |Δz| at and beyond: occlusion or no overlap, not counted (m)
    double max_depth = 4.0;     ///< depth beyond is not used (m)
    int pixel_step = 2;         ///< every pixel_step-th pixel of image j, in both directions
    double min_overlap = 0.05;  ///< a pair overlapping less (share of pixels used) is left out
};

struct ConsistencyPair {
    size_t i = 0, j = 0;  ///< frame indices, j = i + gap
    int gap = 0;
    size_t compared = 0;    ///< reprojected pixels within `overlap` of frame i's depth
    double median = 0;      ///< median |Δz| over them, metres
    double within_1cm = 0;  ///< share of them with |Δz| < 1 cm
};

struct ConsistencyGap {
    int gap = 0;
    size_t pairs = 0;
    double mean_median = 0, mean_within_1cm = 0;  ///< over the pairs of this gap
};

struct ConsistencyResult {
    std::vector<ConsistencyPair> pairs;  ///< by increasing gap, then i
    std::vector<ConsistencyGap> gaps;    ///< one per distinct gap that has pairs, increasing
    double mean_median = 0, mean_within_1cm = 0;  ///< over all pairs; 0 when there are none
    size_t skipped = 0;  ///< pairs without both poses, or overlapping too little
};

/// Depth consistency of `poses` (T_world_camera per frame, std::nullopt where the trajectory has
/// none) over the frames 0 .. poses.size() - 1 of a sequence whose depth images (metres, 0 =
/// invalid) `depth` returns. Pairs (i, i + gap) for i = 0, stride, 2 stride, ... per distinct
/// gap. The pairs are scored a batch at a time, so few images are held at once; `depth` may be
/// called from several threads at once. The median of an even count is the mean of the middle
/// two. Throws std::invalid_argument for a gap or stride below 1, a pixel step below 1, a
/// non-positive overlap or a min_overlap outside [0, 1].
ConsistencyResult depth_consistency(const std::function<DepthImage(size_t)>& depth,
                                    const std::vector<std::optional<Eigen::Isometry3d>>& poses,
                                    const Intrinsics& K, const ConsistencyConfig& config = {});

/// Depth consistency of each trajectory over the frames of `sequence` from the first to the last
/// that trajectories[0] has a pose for (a scan of part of a sequence is scored on that part),
/// poses matched to the depth stamps by poses_at. Frame indices in the pairs are the sequence's.
/// Throws NoPoseAtDepthStamps when trajectories[0] has no pose at any depth stamp.
struct NoPoseAtDepthStamps : std::invalid_argument {
    using std::invalid_argument::invalid_argument;
};
struct SequenceConsistency {
    size_t first = 0, last = 0;              ///< the frames scored
    std::vector<ConsistencyResult> results;  ///< one per trajectory, in order
};
SequenceConsistency sequence_consistency(const TumSequence& sequence,
                                         const std::vector<const Trajectory*>& trajectories,
                                         const ConsistencyConfig& config = {},
                                         double max_difference = 0.02);

/// The trajectory's pose at each of `stamps`: interpolated (slerp, linear translation) between
/// the poses just before and after it when both are within max_difference seconds, else the
/// nearest within it, else std::nullopt. A ground truth captured faster than the depth (TUM's
/// motion capture, 100 Hz) is so read at the depth's own instants.
std::vector<std::optional<Eigen::Isometry3d>> poses_at(const std::vector<double>& stamps,
                                                       const Trajectory& trajectory,
                                                       double max_difference = 0.02);

}  // namespace vscan::eval
