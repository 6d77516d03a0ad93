#pragma once
/// @brief The model seam of the registration core: what the solver (icp/solver.hpp) asks of
/// anything it moves, whether a rigid pose, a kinematic chain, a deformation graph or a
/// blendshape rig.
///
/// A model has a runtime number of parameters, grouped into blocks (a rigid pose is one block of
/// 6, a deformation graph one block of 6 per node, a joint angle a block of 1). It owns a set of
/// model points; for point i it says where the point is at the current parameters, its normal,
/// and its Jacobian d point_i / d dx over only the blocks the point depends on (a
/// deformation-graph vertex moves with ~4 nodes). The solver's step dx is applied by
/// retraction, x <- x [+] dx (a rotation is updated by exp(dx) R, a weight by addition), and
/// parameters may carry box bounds (joint limits, blendshape weights in [0, 1]).
#include <cstddef>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace vscan::icp {

/// @brief How the parameter vector is cut into blocks: block b spans columns
/// [offset(b), offset(b) + size(b)). Normal equations are stored by pairs of blocks.
class BlockLayout {
  public:
    BlockLayout() = default;
    /// @brief `count` blocks of `size` parameters each.
    BlockLayout(int count, int size) {
        offsets_.resize(size_t(count) + 1);
        for (int b = 0; b <= count; ++b) offsets_[size_t(b)] = b * size;
    }
    /// @brief Blocks of the given sizes, in order.
    explicit BlockLayout(const std::vector<int>& sizes) {
        offsets_.assign(1, 0);
        for (int s : sizes) offsets_.push_back(offsets_.back() + s);
    }
    [[nodiscard]] int blocks() const { return offsets_.empty() ? 0 : int(offsets_.size()) - 1; }
    [[nodiscard]] int dim() const { return offsets_.empty() ? 0 : offsets_.back(); }
    [[nodiscard]] int offset(int b) const { return offsets_[size_t(b)]; }
    [[nodiscard]] int size(int b) const { return offsets_[size_t(b) + 1] - offsets_[size_t(b)]; }

  private:
    std::vector<int> offsets_;
};

/// @brief A point attached to a model's surface: the element it lies on (a bone of a kinematic
/// chain, a face of a mesh: the model says) and its coordinates in that element's own frame, so
/// that the model can place it, and differentiate it, at any parameters. What the analytic
/// closest-point query of a model with a surface returns (Model::closest_on_surface).
struct SurfacePoint {
    int element = -1;  ///< -1: none
    Eigen::Vector3d local = Eigen::Vector3d::Zero();
};

/// @brief The Jacobian of one 3D model point: the blocks it depends on (ascending, no repeats)
/// and d point / d dx over their columns, in the same order (3 x sum of their sizes). Reused
/// from point to point by the caller, so it allocates only when a larger point comes.
struct PointJacobian {
    std::vector<int> blocks;
    Eigen::Matrix<double, 3, Eigen::Dynamic> J;
};

class Model {
  public:
    virtual ~Model() = default;

    [[nodiscard]] virtual const BlockLayout& layout() const = 0;
    [[nodiscard]] int dim() const { return layout().dim(); }

    /// @brief Number of model points (the source cloud's points, a mesh's vertices).
    [[nodiscard]] virtual size_t size() const = 0;
    /// @brief Where model point i is at the current parameters. Thread-safe.
    [[nodiscard]] virtual Eigen::Vector3d point(size_t i) const = 0;
    /// @brief Its unit normal at the current parameters; NaN where the model has none.
    [[nodiscard]] virtual Eigen::Vector3d normal(size_t i) const {
        (void)i;
        return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    }
    /// @brief d point(i) / d dx at dx = 0 (blocks and columns: see PointJacobian). Thread-safe.
    virtual void jacobian(size_t i, PointJacobian& J) const = 0;

    /// @brief Applies the step: x <- x [+] dx (dim() entries).
    virtual void retract(const Eigen::VectorXd& dx) = 0;
    /// @brief The parameters, flattened, so that a rejected step can be undone by set_state.
    [[nodiscard]] virtual std::vector<double> state() const = 0;
    virtual void set_state(const std::vector<double>& state) = 0;

    /// @brief Whether the model has an analytic surface with closest points (primitives along the
    /// bones of a hand, say): data-to-model terms then match to the surface itself, not to the
    /// nearest model point, so correspondences cost no search.
    [[nodiscard]] virtual bool has_surface() const { return false; }
    /// @brief The closest point of the surface to `query` at the current parameters: where it is
    /// attached, its position and its outward unit normal; false when there is none. The blocks
    /// that a surface point depends on must be among those some model point depends on (the
    /// sparsity pattern is declared from the model points). Thread-safe.
    virtual bool closest_on_surface(const Eigen::Vector3d& query, SurfacePoint& at,
                                    Eigen::Vector3d& point, Eigen::Vector3d& normal) const {
        (void)query, (void)at, (void)point, (void)normal;
        return false;
    }
    /// @brief Where an attached point is at the current parameters. Thread-safe.
    [[nodiscard]] virtual Eigen::Vector3d surface_point(const SurfacePoint& at) const {
        (void)at;
        return Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
    }
    /// @brief d surface_point(at) / d dx at dx = 0. Thread-safe.
    virtual void surface_jacobian(const SurfacePoint& at, PointJacobian& J) const {
        (void)at;
        J.blocks.clear();
        J.J.resize(3, 0);
    }

    /// @brief Box bounds lo <= x <= hi on parameters that live in a vector space (joint angles,
    /// blendshape weights): value(), lower() and upper() have dim() entries, +-inf where a
    /// parameter is unbounded (and value() is then unused). Models without bounds keep these.
    [[nodiscard]] virtual bool bounded() const { return false; }
    /// @brief Whether value() holds the parameters (vector parameters, additive retraction):
    /// what priors on the parameters themselves (icp/terms.hpp GaussianPrior) need.
    [[nodiscard]] virtual bool has_values() const { return bounded(); }
    [[nodiscard]] virtual Eigen::VectorXd value() const { return Eigen::VectorXd::Zero(dim()); }
    [[nodiscard]] virtual Eigen::VectorXd lower() const {
        return Eigen::VectorXd::Constant(dim(), -std::numeric_limits<double>::infinity());
    }
    [[nodiscard]] virtual Eigen::VectorXd upper() const {
        return Eigen::VectorXd::Constant(dim(), std::numeric_limits<double>::infinity());
    }

    /// @brief The size of a step for the convergence test (the solver stops below its
    /// tolerance). By default the largest |dx_j|; a rigid model weighs rotation (rad) against
    /// translation over a length scale.
    [[nodiscard]] virtual double step_size(const Eigen::VectorXd& dx) const {
        return dx.size() ? dx.lpNorm<Eigen::Infinity>() : 0.0;
    }
};

}  // namespace vscan::icp
