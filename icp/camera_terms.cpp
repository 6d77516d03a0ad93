#include "icp/camera_terms.hpp"

#include <cmath>

#include "icp/bilinear.hpp"

namespace vscan::icp {

bool PinholeView::project(const Eigen::Vector3d& p_world, Eigen::Vector2d& uv,
                          Eigen::Matrix<double, 2, 3>* J_world) const {
    const Eigen::Vector3d p = T_camera_world * p_world;
    if (!(p.z() > 0)) return false;
    const double inv_z = 1.0 / p.z();
    uv = {fx * p.x() * inv_z + cx, fy * p.y() * inv_z + cy};
    if (J_world) {
        Eigen::Matrix<double, 2, 3> J;
        J << fx * inv_z, 0, -fx * p.x() * inv_z * inv_z, 0, fy * inv_z, -fy * p.y() * inv_z * inv_z;
        *J_world = J * T_camera_world.linear();
    }
    return true;
}

bool sample_with_gradient(const Image<float>& image, double x, double y, double& value,
                          Eigen::Vector2d& gradient) {
    if (image.empty() || !(x >= 0) || !(y >= 0) || x > image.width - 1 || y > image.height - 1)
        return false;
    const int x0 = std::min(int(x), std::max(0, image.width - 2)),
              y0 = std::min(int(y), std::max(0, image.height - 2));
    const int x1 = std::min(x0 + 1, image.width - 1), y1 = std::min(y0 + 1, image.height - 1);
    const double fx = x - x0, fy = y - y0;
    const double a = image(x0, y0), b = image(x1, y0), c = image(x0, y1), d = image(x1, y1);
    if (!std::isfinite(a + b + c + d)) return false;
    value = bilinear_blend(a, b, c, d, fx, fy);
    gradient = {(1 - fy) * (b - a) + fy * (d - c), (1 - fx) * (c - a) + fx * (d - b)};
    return true;
}

namespace {

/// The 2 x k Jacobian of a model point's projection: d pi / d p_world times its 3 x k Jacobian.
bool projected(const PinholeView& view, const Model& model, size_t i, Eigen::Vector2d& uv,
               PointJacobian& J, Eigen::MatrixXd& J2) {
    Eigen::Matrix<double, 2, 3> Jp;
    if (!view.project(model.point(i), uv, &Jp)) return false;
    model.jacobian(i, J);
    J2.noalias() = Jp * J.J;
    return true;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
ProjectedLandmarkTerm::ProjectedLandmarkTerm(PinholeView view,
                                             std::vector<Observation> observations, double weight,
                                             RobustKernel kernel)
    : Term(weight),
      view_(view),
      observations_(std::move(observations)),
      kernel_(kernel),
      weights_(observations_.size(), 1.0) {}

void ProjectedLandmarkTerm::declare(const Model& model, SparsityPattern& pattern) const {
    PointJacobian J;
    for (const auto& o : observations_) {
        model.jacobian(o.model_point, J);
        pattern.add(J.blocks);
    }
}

void ProjectedLandmarkTerm::update(const Model& model) {
    for (size_t k = 0; k < observations_.size(); ++k) {
        Eigen::Vector2d uv;
        weights_[k] = view_.project(model.point(observations_[k].model_point), uv)
                          ? double(kernel_.weight(float((uv - observations_[k].pixel).norm())))
                          : 0.0;
    }
}

void ProjectedLandmarkTerm::linearise(const Model& model, NormalEquations& equations) const {
    PointJacobian J;
    Eigen::MatrixXd J2;
    for (size_t k = 0; k < observations_.size(); ++k) {
        Eigen::Vector2d uv;
        if (weights_[k] <= 0 || !projected(view_, model, observations_[k].model_point, uv, J, J2))
            continue;
        equations.add(J.blocks, J2, uv - observations_[k].pixel, weight_ * weights_[k]);
    }
}

double ProjectedLandmarkTerm::cost(const Model& model, const Eigen::VectorXd&) const {
    double sum = 0;
    for (size_t k = 0; k < observations_.size(); ++k) {
        Eigen::Vector2d uv;
        if (weights_[k] <= 0 || !view_.project(model.point(observations_[k].model_point), uv))
            continue;
        sum += weights_[k] * (uv - observations_[k].pixel).squaredNorm();
    }
    return weight_ * sum;
}

// ---------------------------------------------------------------------------------------------
SilhouetteTerm::SilhouetteTerm(PinholeView view, const Image<float>& distance, double weight,
                               std::vector<size_t> points)
    : Term(weight), view_(view), distance_(&distance), points_(std::move(points)) {}

void SilhouetteTerm::declare(const Model& model, SparsityPattern& pattern) const {
    PointJacobian J;
    const size_t n = points_.empty() ? model.size() : points_.size();
    for (size_t k = 0; k < n; ++k) {
        model.jacobian(points_.empty() ? k : points_[k], J);
        pattern.add(J.blocks);
    }
}

void SilhouetteTerm::update(const Model& model) {
    outside_.clear();
    const size_t n = points_.empty() ? model.size() : points_.size();
    for (size_t k = 0; k < n; ++k) {
        const size_t i = points_.empty() ? k : points_[k];
        Eigen::Vector2d uv, g;
        double d = 0;
        if (view_.project(model.point(i), uv) &&
            sample_with_gradient(*distance_, uv.x(), uv.y(), d, g) && d > 0)
            outside_.push_back(i);
    }
}

void SilhouetteTerm::linearise(const Model& model, NormalEquations& equations) const {
    PointJacobian J;
    Eigen::MatrixXd J2;
    for (size_t i : outside_) {
        Eigen::Vector2d uv, g;
        double d = 0;
        if (!projected(view_, model, i, uv, J, J2) ||
            !sample_with_gradient(*distance_, uv.x(), uv.y(), d, g))
            continue;
        // r = D(pi(m)), J = grad D^T d pi / d x.
        equations.add(J.blocks, g.transpose() * J2, Eigen::Matrix<double, 1, 1>(d), weight_);
    }
}

double SilhouetteTerm::cost(const Model& model, const Eigen::VectorXd&) const {
    double sum = 0;
    for (size_t i : outside_) {
        Eigen::Vector2d uv, g;
        double d = 0;
        if (view_.project(model.point(i), uv) &&
            sample_with_gradient(*distance_, uv.x(), uv.y(), d, g))
            sum += d * d;
    }
    return weight_ * sum;
}

TermReport SilhouetteTerm::report(const Model& model) const {
    TermReport r = Term::report(model);
    r.residuals = points_.empty() ? model.size() : points_.size();
    r.inliers = outside_.size();
    r.rmse = outside_.empty() || !(weight_ > 0)
                 ? 0.0
                 : std::sqrt(cost(model, Eigen::VectorXd()) / weight_ / double(outside_.size()));
    return r;
}

}  // namespace vscan::icp
