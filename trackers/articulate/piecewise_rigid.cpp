#include "trackers/articulate/piecewise_rigid.hpp"

#include <stdexcept>

#include "icp/se3.hpp"

namespace vscan::articulate {

PiecewiseRigidModel::PiecewiseRigidModel(std::vector<Eigen::Vector3d> points,
                                         std::vector<Eigen::Vector3d> normals,
                                         std::vector<int> part,
                                         std::vector<Eigen::Isometry3d> transforms,
                                         double length_scale)
    : points_(std::move(points)),
      normals_(std::move(normals)),
      part_(std::move(part)),
      T_(std::move(transforms)),
      length_scale_(length_scale > 0 ? length_scale : 1.0),
      layout_(int(T_.size()), 6) {
    if (part_.size() != points_.size())
        throw std::invalid_argument("PiecewiseRigidModel: one part per point expected");
    if (!normals_.empty() && normals_.size() != points_.size())
        throw std::invalid_argument("PiecewiseRigidModel: one normal per point expected");
    centroid_.assign(T_.size(), Eigen::Vector3d::Zero());
    std::vector<double> count(T_.size(), 0);
    for (size_t i = 0; i < points_.size(); ++i) {
        const int p = part_[i];
        if (p < 0 || p >= int(T_.size()))
            throw std::out_of_range("PiecewiseRigidModel: point " + std::to_string(i) +
                                    " names part " + std::to_string(p));
        centroid_[size_t(p)] += points_[i];
        count[size_t(p)] += 1;
    }
    for (size_t p = 0; p < T_.size(); ++p)
        if (count[p] > 0) centroid_[p] /= count[p];
    update_pivots();
}

Eigen::Vector3d PiecewiseRigidModel::normal(size_t i) const {
    if (normals_.empty()) return Model::normal(i);
    return T_[size_t(part_[i])].linear() * normals_[i];
}

void PiecewiseRigidModel::jacobian(size_t i, icp::PointJacobian& J) const {
    const int p = part_[i];
    J.blocks.assign(1, p);
    J.J = icp::rigid_point_jacobian(point(i), pivot_[size_t(p)]);
}

void PiecewiseRigidModel::retract(const Eigen::VectorXd& dx) {
    for (size_t p = 0; p < T_.size(); ++p)
        T_[p] = icp::exp_se3_about(icp::Vector6d(dx.segment<6>(Eigen::Index(6 * p))), pivot_[p]) *
                T_[p];
    update_pivots();
}

std::vector<double> PiecewiseRigidModel::state() const {
    std::vector<double> s;
    s.reserve(16 * T_.size());
    for (const auto& T : T_) s.insert(s.end(), T.matrix().data(), T.matrix().data() + 16);
    return s;
}

void PiecewiseRigidModel::set_state(const std::vector<double>& s) {
    if (s.size() != 16 * T_.size()) return;
    for (size_t p = 0; p < T_.size(); ++p)
        T_[p].matrix() = Eigen::Map<const Eigen::Matrix4d>(s.data() + 16 * p);
    update_pivots();
}

double PiecewiseRigidModel::step_size(const Eigen::VectorXd& dx) const {
    double s = 0;
    for (size_t p = 0; p < T_.size(); ++p) {
        const auto d = dx.segment<6>(Eigen::Index(6 * p));
        s = std::max({s, d.head<3>().norm(), d.tail<3>().norm() / length_scale_});
    }
    return s;
}

void PiecewiseRigidModel::update_pivots() {
    pivot_.resize(T_.size());
    for (size_t p = 0; p < T_.size(); ++p) pivot_[p] = T_[p] * centroid_[p];
}

void JointTerm::declare(const icp::Model&, icp::SparsityPattern& pattern) const {
    for (const auto& j : joints_) pattern.add_pair(std::min(j.a, j.b), std::max(j.a, j.b));
}

void JointTerm::linearise(const icp::Model&, icp::NormalEquations& equations) const {
    std::vector<int> blocks(2);
    Eigen::Matrix<double, 3, 12> J;
    for (const auto& j : joints_) {
        const Eigen::Vector3d ya = model_->transform(j.a) * j.x, yb = model_->transform(j.b) * j.x;
        const int ca = j.a < j.b ? 0 : 6, cb = 6 - ca;
        J.middleCols<6>(ca) = icp::rigid_point_jacobian(ya, model_->pivot(j.a));
        J.middleCols<6>(cb) = -icp::rigid_point_jacobian(yb, model_->pivot(j.b));
        blocks[0] = std::min(j.a, j.b);
        blocks[1] = std::max(j.a, j.b);
        equations.add(blocks, J, ya - yb, weight_ * j.weight);
    }
}

double JointTerm::cost(const icp::Model&, const Eigen::VectorXd&) const {
    double sum = 0;
    for (const auto& j : joints_)
        sum +=
            j.weight * (model_->transform(j.a) * j.x - model_->transform(j.b) * j.x).squaredNorm();
    return weight_ * sum;
}

}  // namespace vscan::articulate
