#pragma once
/// @brief How parameters move the source: the seam through which rigid, articulated,
/// deformation-graph and blendshape models plug into the same solver.
///
/// The solver (icp/registration.hpp) only ever asks a parameterisation where source point i
/// lands (apply), how that point moves with the N parameters (jacobian, 3 x N at the current
/// estimate, dx = 0), to take a step (update), and to add its prior rows to the normal
/// equations (add_prior: E = E_match + E_prior, one linear system). An articulated model
/// returns per-point Jacobians of its bone's chain (v x (p - c) per joint), a deformation
/// graph those of the nodes around the point; the residuals and kernels do not change.
#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include "icp/linear_system.hpp"
#include "icp/point_cloud.hpp"
#include "icp/se3.hpp"

namespace vscan::icp {

template <int N>
class Parameterisation {
  public:
    static constexpr int kDim = N;
    using Vector = Eigen::Matrix<double, N, 1>;
    using Jacobian = Eigen::Matrix<double, 3, N>;

    virtual ~Parameterisation() = default;
    /// @brief Called once before each linearisation with the source points (their own frame).
    virtual void linearise(const std::vector<Eigen::Vector3f>& source) { (void)source; }
    /// @brief Where source point i (position p, source frame) lands with the current parameters.
    [[nodiscard]] virtual Eigen::Vector3d apply(size_t i, const Eigen::Vector3d& p) const = 0;
    /// @brief d apply(i, p) / d dx at dx = 0, given the landed point `moved` = apply(i, p).
    [[nodiscard]] virtual Jacobian jacobian(size_t i, const Eigen::Vector3d& moved) const = 0;
    /// @brief Applies the step dx that the solver found.
    virtual void update(const Vector& dx) = 0;
    /// @brief Adds E_prior's rows (damping, limits, smoothness, temporal) to `system`, linearised
    /// at the current parameters, with the same sign conventions as the data rows.
    virtual void add_prior(LinearSystem<N>& system) const { (void)system; }
    /// @brief The parameters, flattened, so that a rejected (Levenberg-Marquardt) step can be
    /// undone by set_state.
    [[nodiscard]] virtual std::vector<double> state() const = 0;
    virtual void set_state(const std::vector<double>& state) = 0;
};

/// @brief Rigid SE(3), 6 parameters, twist rotation first (icp/se3.hpp): T <- exp_se3_about(dx,
/// c) T with c the centroid of the moved source, so the rotation and translation columns of the
/// Jacobian [-[m - c]x | I] have comparable size wherever the data lie.
///
/// Prior: `damping` adds damping * I to JᵀWJ (a Tikhonov prior that keeps each step short,
/// E_prior = damping |dx|^2); 0 (the default) adds nothing.
class RigidParameterisation final : public Parameterisation<6> {
  public:
    explicit RigidParameterisation(const Eigen::Isometry3d& T = Eigen::Isometry3d::Identity(),
                                   double damping = 0.0)
        : T_(T), damping_(damping) {}

    void linearise(const std::vector<Eigen::Vector3f>& source) override {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (const auto& p : source) sum += p.cast<double>();
        pivot_ = source.empty() ? T_.translation() : T_ * (sum / double(source.size()));
    }
    [[nodiscard]] Eigen::Vector3d apply(size_t, const Eigen::Vector3d& p) const override {
        return T_ * p;
    }
    [[nodiscard]] Jacobian jacobian(size_t, const Eigen::Vector3d& moved) const override {
        Jacobian J;
        J.leftCols<3>() = -skew(moved - pivot_);
        J.rightCols<3>().setIdentity();
        return J;
    }
    void update(const Vector& dx) override { T_ = exp_se3_about(dx, pivot_) * T_; }
    void add_prior(LinearSystem<6>& system) const override {
        if (damping_ > 0) system.JtJ.diagonal().array() += damping_;
    }
    [[nodiscard]] std::vector<double> state() const override {
        return {T_.matrix().data(), T_.matrix().data() + 16};
    }
    void set_state(const std::vector<double>& s) override {
        if (s.size() == 16) T_.matrix() = Eigen::Map<const Eigen::Matrix4d>(s.data());
    }

    [[nodiscard]] const Eigen::Isometry3d& transform() const { return T_; }
    void set_transform(const Eigen::Isometry3d& T) { T_ = T; }

  private:
    Eigen::Isometry3d T_;
    Eigen::Vector3d pivot_ = Eigen::Vector3d::Zero();
    double damping_ = 0;
};

}  // namespace vscan::icp
