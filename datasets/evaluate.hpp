#pragma once
/// @brief Evaluation against ground truth: ATE and RPE as the TUM RGB-D benchmark defines them
/// (Sturm et al., IROS 2012), and surface accuracy / completeness of a mesh against a GT mesh.
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "io/mesh.hpp"
#include "io/trajectory.hpp"

namespace vscan::eval {

struct ErrorStats {
    size_t count = 0;
    double rmse = 0, mean = 0, median = 0, std = 0, min = 0, max = 0;
};
/// Summary statistics as TUM's scripts print them (std is the population std, as numpy's).
ErrorStats error_stats(std::vector<double> errors);

struct AteResult {
    ErrorStats error;                                        ///< metres, per matched pose
    std::vector<std::pair<size_t, size_t>> matches;          ///< (gt index, est index)
    std::vector<double> errors;                              ///< per match, in match order
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  ///< gt ≈ s R est + t
    Eigen::Vector3d translation = Eigen::Vector3d::Zero();
    double scale = 1.0;
};

/// Absolute trajectory error exactly as TUM's evaluate_ate.py: stamps associated greedily
/// (closest first, one-to-one, |Δt| < max_difference), positions only, Horn's closed-form
/// alignment with the determinant fix, no scale (Umeyama with scale when `with_scale`).
/// Throws std::invalid_argument when fewer than two poses match.
AteResult compute_ate(const Trajectory& gt, const Trajectory& est, double max_difference = 0.02,
                      bool with_scale = false);

enum class DeltaUnit { kSeconds, kFrames, kMetres };

struct RpeResult {
    ErrorStats translation;  ///< metres
    ErrorStats rotation;     ///< degrees
    size_t pairs = 0;
};

/// Relative pose error over a fixed interval (TUM benchmark, Sturm et al. 2012, eq. 1–2):
/// E_i = (Q_i⁻¹ Q_j)⁻¹ (P_i⁻¹ P_j) for each matched pose i and the matched pose j one `delta`
/// later (seconds of time, frames, or metres travelled along the ground truth).
RpeResult compute_rpe(const Trajectory& gt, const Trajectory& est, double delta = 1.0,
                      DeltaUnit unit = DeltaUnit::kSeconds, double max_difference = 0.02);

/// Whole-pose alignment T_gt_est = chordal mean of T_gt_i · T_est_i⁻¹ over matched stamps:
/// moves anything expressed in the estimate's world frame (a mesh) into the GT frame. Unlike a
/// positions-only fit, it is well defined for short or nearly straight trajectories.
Eigen::Isometry3d align_poses(const Trajectory& gt, const Trajectory& est,
                              double max_difference = 0.02);

struct MeshAccuracy {
    ErrorStats accuracy;  ///< distance mesh → GT (samples on the mesh), metres
    double accuracy_p90 = 0;
    ErrorStats completeness_dist;  ///< distance GT → mesh (samples on the GT), metres
    double completeness_1cm = 0, completeness_2cm = 0, completeness_5cm = 0;  ///< fractions
    std::vector<double> vertex_error;  ///< per vertex of the mesh: distance to GT
};

/// Area-uniform seeded samples on each surface, exact point-to-triangle distances (Embree
/// point queries). `mesh` must already be in the GT frame.
MeshAccuracy compare_meshes(const TriMesh& mesh, const TriMesh& gt, size_t samples = 200000,
                            uint32_t seed = 1);

/// Area-uniform random points on a mesh's triangles.
std::vector<Eigen::Vector3f> sample_surface(const TriMesh& mesh, size_t n, uint32_t seed);

/// Applies a rigid transform to the vertices and normals of a mesh.
void transform_mesh(TriMesh& mesh, const Eigen::Isometry3d& T);

}  // namespace vscan::eval
