#pragma once
/// @brief Candidate part motions: rigid transforms sampled from feature matches, clustered by
/// mean-shift in a 6D motion space (Chang & Zwicker 2008, sections 4.1-4.2).
///
/// A motion T = (R, t) is the point (rho omega, R c + t - c) / h of R^6: omega the rotation's
/// axis-angle vector, c the source's centroid (so the second half is where T moves the centroid
/// to, minus where it was), rho a lever arm that turns radians into lengths (a point rho from
/// the centroid moves rho |omega| under the rotation) and h the bandwidth. Euclidean distance
/// there weighs a rotation error as the displacement it causes at rho from the centroid, and
/// mean-shift with a Gaussian kernel of unit width finds the modes of the motions' density.
#include <cstdint>
#include <vector>

#include <Eigen/Geometry>

#include "trackers/articulate/features.hpp"

namespace vscan::articulate {

using Vector6d = Eigen::Matrix<double, 6, 1>;

/// The motion space's scaling.
struct MotionSpace {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    double lever = 1;      ///< rho (units)
    double bandwidth = 1;  ///< h (units)
    [[nodiscard]] Vector6d encode(const Eigen::Isometry3d& T) const;
    [[nodiscard]] Eigen::Isometry3d decode(const Vector6d& v) const;
};

struct MotionSamplingConfig {
    int matches_per_point = 5;       ///< best spin-image matches tried per source sample
    double min_frame_quality = 1.5;  ///< samples with a less distinct frame give no motion
};

/// @brief Two motions per match of a source sample to a target sample (their frames aligned,
/// with the tangent direction's sign either way), for every source sample with a distinct
/// frame and its best matches.
[[nodiscard]] std::vector<Eigen::Isometry3d> sample_motions(
    const Shape& source, const Shape& target, const std::vector<std::vector<int>>& matches,
    const MotionSamplingConfig& config);

struct MeanShiftConfig {
    int max_seeds = 3000;     ///< seeds drawn (seeded) from the points when there are more
    int max_iterations = 50;  ///< per seed
    double tolerance = 1e-3;  ///< stop when a shift is below (units of the bandwidth)
    double merge = 0.5;       ///< modes closer than this (bandwidths) are one
    uint64_t seed = 1;
};

struct Mode {
    Vector6d centre;     ///< in motion-space units
    double support = 0;  ///< points whose seed converged here, scaled to all points
};

/// @brief Mean-shift with a unit Gaussian kernel (cut at 3) over `points`, already scaled:
/// modes sorted by support, strongest first.
[[nodiscard]] std::vector<Mode> mean_shift(const std::vector<Vector6d>& points,
                                           const MeanShiftConfig& config = {});

}  // namespace vscan::articulate
