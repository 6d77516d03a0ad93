#pragma once
/// @brief The rigid model: a point set moved by one pose T in SE(3), 6 parameters, twist
/// rotation first (icp/se3.hpp). The step is T <- exp_se3_about(dx, c) T with c the centroid of
/// the moved points, so that the rotation and translation columns of the Jacobian
/// [-[m - c]x | I] have comparable size wherever the data lie.
#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include "icp/model.hpp"
#include "icp/se3.hpp"

namespace vscan::icp {

class RigidModel final : public Model {
  public:
    /// `points` (and `normals`, empty or of the same size) must outlive the model.
    /// `length_scale` converts translation to the rotation's units in step_size():
    /// max(|omega|, |v| / length_scale).
    RigidModel(const std::vector<Eigen::Vector3f>& points, const Eigen::Isometry3d& T,
               double length_scale = 1.0, const std::vector<Eigen::Vector3f>* normals = nullptr)
        : points_(&points), normals_(normals), T_(T), length_scale_(length_scale) {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (const auto& p : points) sum += p.cast<double>();
        centroid_ =
            points.empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(sum / double(points.size()));
        update_pivot();
    }

    [[nodiscard]] const BlockLayout& layout() const override { return layout_; }
    [[nodiscard]] size_t size() const override { return points_->size(); }
    [[nodiscard]] Eigen::Vector3d point(size_t i) const override {
        return T_ * (*points_)[i].cast<double>();
    }
    [[nodiscard]] Eigen::Vector3d normal(size_t i) const override {
        if (!normals_ || normals_->size() != points_->size()) return Model::normal(i);
        return T_.linear() * (*normals_)[i].cast<double>();
    }
    void jacobian(size_t i, PointJacobian& J) const override {
        J.blocks.assign(1, 0);
        J.J = rigid_point_jacobian(point(i), pivot_);
    }
    void retract(const Eigen::VectorXd& dx) override {
        T_ = exp_se3_about(Vector6d(dx.head<6>()), pivot_) * T_;
        update_pivot();
    }
    [[nodiscard]] std::vector<double> state() const override {
        return {T_.matrix().data(), T_.matrix().data() + 16};
    }
    void set_state(const std::vector<double>& s) override {
        if (s.size() == 16) T_.matrix() = Eigen::Map<const Eigen::Matrix4d>(s.data());
        update_pivot();
    }
    [[nodiscard]] double step_size(const Eigen::VectorXd& dx) const override {
        return std::max(dx.head<3>().norm(), dx.tail<3>().norm() / length_scale_);
    }

    [[nodiscard]] const Eigen::Isometry3d& transform() const { return T_; }
    void set_transform(const Eigen::Isometry3d& T) {
        T_ = T;
        update_pivot();
    }

  private:
    const std::vector<Eigen::Vector3f>* points_;
    const std::vector<Eigen::Vector3f>* normals_;
    Eigen::Isometry3d T_;
    double length_scale_;
    Eigen::Vector3d centroid_, pivot_;
    BlockLayout layout_{1, 6};
    void update_pivot() {
        pivot_ = points_->empty() ? T_.translation() : Eigen::Vector3d(T_ * centroid_);
    }
};

}  // namespace vscan::icp
