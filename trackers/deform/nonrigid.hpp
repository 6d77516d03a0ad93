#pragma once
/// @brief Non-rigid registration of a source mesh onto a target (a mesh, a point cloud or a
/// depth image's points) with an embedded deformation graph, on the core solver.
///
/// Energy (Li, Sumner, Pauly, "Global Correspondence Optimization for Non-Rigid Registration of
/// Depth Scans", SGP 2008; Li et al. 2009), every term normalised by its count so that the
/// weights are unit-free:
///   E = E_data / N_v + stiffness E_reg / (2 N_edges) + w_lm E_landmarks / N_lm
///       + w_sym E_sym / N_target
///   E_data: robust point-to-plane + point-to-point from each deformed vertex to its closest
///           target point (searched again at every iteration, within a gate, with compatible
///           normals), the Welsch kernel by default, so that noise, outliers and missing parts
///           do not pull the surface;
///   E_sym:  each target point to its closest deformed vertex (TargetToModelTerm);
///   E_reg:  the graph's smoothness (GraphSmoothnessTerm; the rotations are kept rotations).
/// Schedule: the stiffness starts high (the first stage is nearly rigid) and is divided by a
/// constant factor per stage down to its final value (Li et al. 2008's relaxation); each stage
/// runs Levenberg-Marquardt iterations until the step is small.
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "icp/kernels.hpp"
#include "icp/point_cloud.hpp"
#include "icp/solver.hpp"
#include "io/mesh.hpp"
#include "trackers/deform/deformation_graph.hpp"

namespace vscan::deform {

/// What the source is registered to: points with normals, and the mesh when it has faces
/// (exact closest points on its triangles then).
struct Target {
    icp::PointCloud cloud;                ///< points and unit normals
    std::shared_ptr<const TriMesh> mesh;  ///< optional: closest points on faces
    [[nodiscard]] double diagonal() const { return icp::bounding_diagonal(cloud); }
};

/// @brief A target from a mesh (vertex normals from its faces; a mesh without faces is a
/// point cloud and gets PCA normals). Throws std::invalid_argument if it has no vertices.
[[nodiscard]] Target make_target(const TriMesh& mesh);
/// @brief A target from points (PCA normals where missing).
[[nodiscard]] Target make_target(icp::PointCloud cloud);

struct Landmark {
    int source_vertex = 0;
    Eigen::Vector3d target = Eigen::Vector3d::Zero();
};

struct NonRigidConfig {
    GraphConfig graph;
    double plane_weight = 1.0;  ///< of the point-to-plane part of E_data
    double point_weight = 0.1;  ///< of the point-to-point part
    icp::KernelType kernel = icp::KernelType::Welsch;
    /// Kernel scale and correspondence gate as fractions of the source's diagonal, at the first
    /// stage and the last (interpolated geometrically over the stages).
    double kernel_scale_start = 0.02, kernel_scale_end = 0.005;
    double max_distance_start = 0.1, max_distance_end = 0.03;
    double max_normal_angle_deg = 60.0;
    /// The normal test of the target-to-model term (E_sym) on a mesh target with smoothed
    /// normals (normal_rings > 0), degrees: the target point's smoothed normal against the
    /// deformed vertex's, only to keep a point from pulling the far side of a thin part (a
    /// half-space test at 90). Elsewhere (a cloud's own normals) E_sym tests as E_data does.
    double max_normal_angle_reverse_deg = 90.0;
    /// A mesh target's normals (the plane of E_data, and both normal tests) from its unit face
    /// normals summed over this many rings (robust_terms.hpp: smoothed_normals); 0: its
    /// area-weighted vertex normals and each match's face normal, as before.
    int normal_rings = 2;
    /// On a mesh target: closest points on the triangles around this many nearest target
    /// vertices (LocalMeshSearch); 0: on all its triangles (Embree, exact).
    int search_vertices = 1;
    /// On a point-cloud target: drop source-to-target matches on the cloud's border points
    /// (robust_terms.hpp: border_points). Off: measured mixed (docs/DEFORM.md).
    bool drop_border = false;
    /// Match to the closest point on the target mesh's triangles (exact); false: to its closest
    /// vertex (a k-d tree), which a target with outliers or noise (spiky triangles) prefers.
    bool closest_on_faces = true;
    double landmark_weight = 1.0;  ///< w_lm
    /// Weight of the symmetric data term, target -> model (each target point pulls its closest
    /// deformed vertex; normalised by the target's point count); 0 leaves it out.
    double symmetric_weight = 1.0;
    double stiffness_start = 1.0, stiffness_end = 0.001;
    int stages = 5;
    int iterations = 6;       ///< Levenberg-Marquardt iterations per stage at most
    double tolerance = 1e-3;  ///< stage ends when the step (rad, node spacings) is below
};

struct StageReport {
    double stiffness = 0;
    int iterations = 0;
    double energy = 0;  ///< total at the stage's end
    double data = 0, smoothness = 0, landmarks = 0;
    double rmse = 0;          ///< RMSE of the inlier point-to-plane residuals (units)
    double inlier_ratio = 0;  ///< source vertices with a match of non-zero weight
    double seconds = 0;
};

struct NonRigidResult {
    std::vector<Eigen::Vector3d> vertices;  ///< the deformed source, its vertex order
    std::vector<Eigen::Vector3d> normals;
    std::vector<StageReport> stages;
    /// Per source vertex: the closest target point to the deformed vertex and its distance
    /// (NaN where none lies within the last gate).
    std::vector<Eigen::Vector3d> matched;
    std::vector<double> distance;
    double seconds = 0;
};

/// Progress: (stage, stages) after each stage.
using Progress = std::function<void(int, int)>;

/// @brief Deforms one source mesh onto successive targets, keeping its graph and the last
/// deformation (a sequence starts each frame from the previous result).
class NonRigidRegistration {
  public:
    /// Throws std::invalid_argument for a mesh without vertices.
    NonRigidRegistration(const TriMesh& source, const NonRigidConfig& config);
    ~NonRigidRegistration();

    /// @brief Registers the (currently deformed) source to `target`. Landmarks name source
    /// vertices (checked: std::out_of_range for one that does not exist). Throws
    /// std::runtime_error when no source vertex finds a target point within the first gate.
    NonRigidResult register_to(const Target& target, const std::vector<Landmark>& landmarks,
                               const Progress& progress = {});

    [[nodiscard]] const DeformationModel& model() const;
    /// @brief Starts from a given motion of each source vertex (the part motions of an
    /// articulated registration): every node takes the motion of the vertex it sits on.
    /// Throws std::invalid_argument unless there is one motion per source vertex.
    void initialise(const std::vector<Eigen::Isometry3d>& vertex_motions);
    /// @brief Moves the current deformation on by a motion per source vertex: every node's
    /// motion becomes the motion of the vertex it sits on, after its own (a sequence's next
    /// frame started from the previous result moved part by part). Throws
    /// std::invalid_argument unless there is one motion per source vertex.
    void compose(const std::vector<Eigen::Isometry3d>& vertex_motions);
    /// @brief The deformation (every node's rotation and translation), to try two starts of a
    /// frame and keep one; set_state restores one that state() returned.
    [[nodiscard]] std::vector<double> state() const;
    void set_state(const std::vector<double>& state);
    [[nodiscard]] double diagonal() const { return diagonal_; }

  private:
    NonRigidConfig config_;
    double diagonal_ = 0;
    std::unique_ptr<DeformationModel> model_;
    std::unique_ptr<icp::SolverWorkspace> workspace_;  // pattern and factorisation, kept
    size_t workspace_terms_ = 0;
};

/// @brief Vertex positions and unit vertex normals (area-weighted from the faces; none for a
/// mesh without faces) of a mesh, in vertex order.
void mesh_vertices(const TriMesh& mesh, std::vector<Eigen::Vector3d>& vertices,
                   std::vector<Eigen::Vector3d>& normals);

}  // namespace vscan::deform
