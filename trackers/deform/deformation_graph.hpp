#pragma once
/// @brief Embedded deformation (Sumner, Schmid, Pauly, "Embedded Deformation for Shape
/// Manipulation", SIGGRAPH 2007): a graph of nodes sampled on the source surface, each with a
/// rotation R_j and a translation t_j, and every vertex carried by its k nearest nodes:
///
///   v_i' = sum_j w_ij [ R_j (v_i - g_j) + g_j + t_j ],   n_i' ~ sum_j w_ij R_j n_i     (eq. 1-2)
///
/// with w_ij = (1 - d_ij / d_i,k+1)^2 normalised (eq. 3; d the distance to the (k+1)-th node).
/// The rotations are kept rotations (updated by exp(dw) R_j), so Sumner's E_rot is zero by
/// construction and the graph's prior is his E_reg alone (GraphSmoothnessTerm). As an icp::Model
/// a vertex depends on its k nodes' blocks of 6 (dw, dt): J = w_ij [ -[R_j (v_i - g_j)]x | I ].
#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include "icp/model.hpp"
#include "icp/term.hpp"
#include "io/mesh.hpp"

namespace vscan::deform {

struct GraphConfig {
    /// Node spacing as a fraction of the source's bounding-box diagonal.
    double node_spacing = 0.05;
    int neighbours = 4;  ///< k: nodes per vertex
    /// Distances along the mesh (Dijkstra over its edges) for the vertex-node weights and node
    /// sampling, so that nodes of one leg do not carry the other; Euclidean for point clouds.
    bool geodesic = true;
};

/// The graph: node positions, the vertices' nodes and weights, node-node edges.
struct DeformationGraph {
    std::vector<Eigen::Vector3d> nodes;               ///< g_j (source frame)
    std::vector<int> node_vertex;                     ///< the source vertex each node sits on
    std::vector<std::vector<int>> vertex_nodes;       ///< per vertex: its nodes, ascending
    std::vector<std::vector<double>> vertex_weights;  ///< matching weights, summing to 1
    std::vector<std::pair<int, int>> edges;           ///< j < k, nodes that share a vertex
    double spacing = 0;                               ///< the node spacing used (units)
};

/// @brief Samples nodes on the vertices of `mesh` (every vertex at most `spacing` from a node,
/// nodes at least `spacing` apart: a greedy pass in vertex order, geodesic when the mesh has
/// faces and config.geodesic), weights each vertex by its k nearest nodes and links nodes that
/// share a vertex. Throws std::invalid_argument for an empty mesh.
[[nodiscard]] DeformationGraph build_graph(const TriMesh& mesh, const GraphConfig& config);

/// @brief The deformed source as an icp::Model: 6 parameters per node.
class DeformationModel final : public icp::Model {
  public:
    /// `vertices` and `normals` (source frame; normals may be empty) are copied.
    DeformationModel(DeformationGraph graph, std::vector<Eigen::Vector3d> vertices,
                     std::vector<Eigen::Vector3d> normals);

    [[nodiscard]] const icp::BlockLayout& layout() const override { return layout_; }
    [[nodiscard]] size_t size() const override { return vertices_.size(); }
    [[nodiscard]] Eigen::Vector3d point(size_t i) const override { return moved_[i]; }
    [[nodiscard]] Eigen::Vector3d normal(size_t i) const override;
    void jacobian(size_t i, icp::PointJacobian& J) const override;
    void retract(const Eigen::VectorXd& dx) override;
    [[nodiscard]] std::vector<double> state() const override;
    void set_state(const std::vector<double>& state) override;
    /// @brief max(|dw_j|, |dt_j| / node spacing) over the nodes.
    [[nodiscard]] double step_size(const Eigen::VectorXd& dx) const override;

    [[nodiscard]] const DeformationGraph& graph() const { return graph_; }
    [[nodiscard]] const Eigen::Matrix3d& rotation(int j) const { return R_[size_t(j)]; }
    [[nodiscard]] const Eigen::Vector3d& translation(int j) const { return t_[size_t(j)]; }
    /// @brief Where node j is now: g_j + t_j.
    [[nodiscard]] Eigen::Vector3d node_position(int j) const {
        return graph_.nodes[size_t(j)] + t_[size_t(j)];
    }
    /// @brief Applies one rigid motion to every node (R_j <- R R_j, g_j + t_j <- T (g_j + t_j)).
    void apply_rigid(const Eigen::Isometry3d& T);
    /// @brief Sets every node's motion: node j moves rigidly by motions[j] (R_j = its rotation,
    /// g_j + t_j = motions[j] g_j), e.g. the part motions of an articulated registration.
    void set_node_motions(const std::vector<Eigen::Isometry3d>& motions);
    [[nodiscard]] const std::vector<Eigen::Vector3d>& moved() const { return moved_; }

  private:
    DeformationGraph graph_;
    std::vector<Eigen::Vector3d> vertices_, normals_;
    std::vector<Eigen::Matrix3d> R_;
    std::vector<Eigen::Vector3d> t_;
    std::vector<Eigen::Vector3d> moved_, moved_normals_;
    icp::BlockLayout layout_;
    void update();
};

/// @brief Sumner's E_reg over the graph's edges, both directions:
///   E = sum_(j,k) | R_j (g_k - g_j) + g_j + t_j - (g_k + t_k) |^2
/// (node k where node j's motion would put it), the stiffness of the deformation. Rows couple
/// the blocks of j and k: d/d dw_j = -[R_j (g_k - g_j)]x, d/d dt_j = I, d/d dt_k = -I.
class GraphSmoothnessTerm final : public icp::Term {
  public:
    explicit GraphSmoothnessTerm(const DeformationModel& model, double weight = 1.0)
        : icp::Term(weight), model_(&model) {}
    [[nodiscard]] std::string name() const override { return "graph_smoothness"; }
    void declare(const icp::Model& model, icp::SparsityPattern& pattern) const override;
    void linearise(const icp::Model& model, icp::NormalEquations& equations) const override;
    [[nodiscard]] double cost(const icp::Model& model, const Eigen::VectorXd& step) const override;

  private:
    const DeformationModel* model_;
    [[nodiscard]] Eigen::Vector3d residual(int j, int k) const;
};

}  // namespace vscan::deform
