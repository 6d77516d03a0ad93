#pragma once
/// @brief The piecewise-rigid model of articulated registration: every point belongs to one
/// part, every part moves by its own pose T_p in SE(3) (a block of 6 parameters, updated as
/// the rigid model is: T_p <- exp_se3_about(dx_p, c_p) T_p about the moved part's centroid),
/// and a joint term keeps neighbouring parts together where they meet.
#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include "icp/model.hpp"
#include "icp/term.hpp"

namespace vscan::articulate {

class PiecewiseRigidModel final : public icp::Model {
  public:
    /// Points (and normals, empty or as many) in the source frame; part[i] in [0, transforms).
    /// `length_scale` turns translation into the rotation's units in step_size().
    PiecewiseRigidModel(std::vector<Eigen::Vector3d> points, std::vector<Eigen::Vector3d> normals,
                        std::vector<int> part, std::vector<Eigen::Isometry3d> transforms,
                        double length_scale);

    [[nodiscard]] const icp::BlockLayout& layout() const override { return layout_; }
    [[nodiscard]] size_t size() const override { return points_.size(); }
    [[nodiscard]] Eigen::Vector3d point(size_t i) const override {
        return T_[size_t(part_[i])] * points_[i];
    }
    [[nodiscard]] Eigen::Vector3d normal(size_t i) const override;
    void jacobian(size_t i, icp::PointJacobian& J) const override;
    void retract(const Eigen::VectorXd& dx) override;
    [[nodiscard]] std::vector<double> state() const override;
    void set_state(const std::vector<double>& state) override;
    /// @brief max over parts of max(|dw_p|, |dt_p| / length_scale).
    [[nodiscard]] double step_size(const Eigen::VectorXd& dx) const override;

    [[nodiscard]] int parts() const { return int(T_.size()); }
    [[nodiscard]] const Eigen::Isometry3d& transform(int p) const { return T_[size_t(p)]; }
    [[nodiscard]] const std::vector<Eigen::Isometry3d>& transforms() const { return T_; }
    [[nodiscard]] const Eigen::Vector3d& pivot(int p) const { return pivot_[size_t(p)]; }
    [[nodiscard]] int part(size_t i) const { return part_[i]; }

  private:
    std::vector<Eigen::Vector3d> points_, normals_;
    std::vector<int> part_;
    std::vector<Eigen::Isometry3d> T_;
    std::vector<Eigen::Vector3d> centroid_, pivot_;
    double length_scale_;
    icp::BlockLayout layout_;
    void update_pivots();
};

/// A joint: a point x (source frame) where parts a and b meet.
struct Joint {
    int a = 0, b = 0;
    Eigen::Vector3d x = Eigen::Vector3d::Zero();
    double weight = 1;  ///< relative (e.g. how many neighbouring pairs of points the joint has)
};

/// @brief E = weight sum_j w_j |T_a x_j - T_b x_j|^2: both parts take the joint to one place.
/// Rows couple blocks a and b: d/d dx_a = [-[T_a x - c_a]x | I], d/d dx_b its negative about c_b.
class JointTerm final : public icp::Term {
  public:
    JointTerm(const PiecewiseRigidModel& model, std::vector<Joint> joints, double weight = 1.0)
        : icp::Term(weight), model_(&model), joints_(std::move(joints)) {}
    [[nodiscard]] std::string name() const override { return "joints"; }
    void declare(const icp::Model& model, icp::SparsityPattern& pattern) const override;
    void linearise(const icp::Model& model, icp::NormalEquations& equations) const override;
    [[nodiscard]] double cost(const icp::Model& model, const Eigen::VectorXd& step) const override;
    [[nodiscard]] const std::vector<Joint>& joints() const { return joints_; }

  private:
    const PiecewiseRigidModel* model_;
    std::vector<Joint> joints_;
};

}  // namespace vscan::articulate
