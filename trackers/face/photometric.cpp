#include "trackers/face/photometric.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace vscan::face {

Image<float> grey_image(const ColorImage& color, double blur_sigma, const Eigen::Vector4i* box) {
    Eigen::Vector4i b(0, 0, color.width - 1, color.height - 1);
    if (box)
        b = Eigen::Vector4i(std::max((*box)[0], 0), std::max((*box)[1], 0),
                            std::min((*box)[2], color.width - 1),
                            std::min((*box)[3], color.height - 1));
    Image<float> g(color.width, color.height, box ? std::numeric_limits<float>::quiet_NaN() : 0.0f);
    if (b[2] < b[0] || b[3] < b[1]) return g;
    for (int v = b[1]; v <= b[3]; ++v)
        for (int u = b[0]; u <= b[2]; ++u) {
            const auto& c = color(u, v);
            g(u, v) = (float(c[0]) + float(c[1]) + float(c[2])) / (3.0f * 255.0f);
        }
    if (!(blur_sigma > 0)) return g;
    // Separable Gaussian, radius 3 sigma, clamped at the box's borders.
    const int radius = std::max(1, int(std::ceil(3 * blur_sigma)));
    std::vector<float> w(size_t(2 * radius + 1));
    float sum = 0;
    for (int k = -radius; k <= radius; ++k)
        sum += w[size_t(k + radius)] = float(std::exp(-0.5 * k * k / (blur_sigma * blur_sigma)));
    for (auto& x : w) x /= sum;
    Image<float> tmp = g;
    for (int v = b[1]; v <= b[3]; ++v)
        for (int u = b[0]; u <= b[2]; ++u) {
            float s = 0;
            for (int k = -radius; k <= radius; ++k)
                s += w[size_t(k + radius)] * g(std::clamp(u + k, b[0], b[2]), v);
            tmp(u, v) = s;
        }
    for (int v = b[1]; v <= b[3]; ++v)
        for (int u = b[0]; u <= b[2]; ++u) {
            float s = 0;
            for (int k = -radius; k <= radius; ++k)
                s += w[size_t(k + radius)] * tmp(u, std::clamp(v + k, b[1], b[3]));
            g(u, v) = s;
        }
    return g;
}

PhotometricTerm::PhotometricTerm(icp::PinholeView view, const Image<float>& image,
                                 std::vector<Observation> observations, double weight,
                                 icp::RobustKernel kernel)
    : Term(weight),
      view_(view),
      image_(&image),
      observations_(std::move(observations)),
      kernel_(kernel),
      weights_(observations_.size(), 0.0) {}

bool PhotometricTerm::residual(const icp::Model& model, size_t k, double& r, Eigen::Vector2d* uv,
                               Eigen::Vector2d* gradient) const {
    Eigen::Vector2d p, g;
    double value = 0;
    if (!view_.project(model.point(observations_[k].model_point), p) ||
        !icp::sample_with_gradient(*image_, p.x(), p.y(), value, g))
        return false;
    r = value - observations_[k].value;
    if (uv) *uv = p;
    if (gradient) *gradient = g;
    return true;
}

void PhotometricTerm::declare(const icp::Model& model, icp::SparsityPattern& pattern) const {
    icp::PointJacobian J;
    for (const auto& o : observations_) {
        model.jacobian(o.model_point, J);
        pattern.add(J.blocks);
    }
}

void PhotometricTerm::update(const icp::Model& model) {
    for (size_t k = 0; k < observations_.size(); ++k) {
        double r = 0;
        weights_[k] = residual(model, k, r) ? double(kernel_.weight(float(std::abs(r)))) : 0.0;
    }
}

void PhotometricTerm::linearise(const icp::Model& model, icp::NormalEquations& equations) const {
    // Rows are stacked, scaled by the square root of their weight, into blocks of up to 64 rows
    // over the same parameter blocks, each added as one product (H += J^T J): one rank-1 update
    // per point would cost as much as the rest of the joint stage.
    constexpr int kRows = 64;
    icp::PointJacobian J;
    Eigen::MatrixXd rows(kRows, 0);
    Eigen::VectorXd r(kRows);
    std::vector<int> blocks;
    int n = 0;
    auto flush = [&] {
        if (n > 0) equations.add(blocks, rows.topRows(n), r.head(n), weight_);
        n = 0;
    };
    for (size_t k = 0; k < observations_.size(); ++k) {
        if (weights_[k] <= 0) continue;
        const size_t i = observations_[k].model_point;
        Eigen::Vector2d uv, g;
        Eigen::Matrix<double, 2, 3> Jp;
        double res = 0;
        if (!residual(model, k, res, &uv, &g) || !view_.project(model.point(i), uv, &Jp)) continue;
        model.jacobian(i, J);
        if (n > 0 && (J.blocks != blocks || J.J.cols() != rows.cols())) flush();
        if (n == 0) {
            blocks = J.blocks;
            if (rows.cols() != J.J.cols()) rows.resize(kRows, J.J.cols());
        }
        // r = I(pi(m)) - c, J = grad I^T d pi / d p d m / d x.
        const double s = std::sqrt(weights_[k]);
        rows.row(n).noalias() = s * ((g.transpose() * Jp) * J.J);
        r[n] = s * res;
        if (++n == kRows) flush();
    }
    flush();
}

double PhotometricTerm::cost(const icp::Model& model, const Eigen::VectorXd&) const {
    double sum = 0;
    for (size_t k = 0; k < observations_.size(); ++k) {
        double r = 0;
        if (weights_[k] > 0 && residual(model, k, r)) sum += weights_[k] * r * r;
    }
    return weight_ * sum;
}

icp::TermReport PhotometricTerm::report(const icp::Model& model) const {
    icp::TermReport rep = Term::report(model);
    rep.residuals = observations_.size();
    double e2 = 0;
    for (size_t k = 0; k < observations_.size(); ++k) {
        double r = 0;
        if (weights_[k] > 0 && residual(model, k, r)) {
            ++rep.inliers;
            e2 += r * r;
        }
    }
    rep.rmse = rep.inliers ? std::sqrt(e2 / double(rep.inliers)) : 0.0;
    return rep;
}

}  // namespace vscan::face
