#include "trackers/articulate/features.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <tbb/parallel_for.h>

#include <Eigen/Eigenvalues>

#include "trackers/deform/nonrigid.hpp"

namespace vscan::articulate {

icp::PointCloud shape_points(const TriMesh& mesh) {
    if (mesh.n_vertices() == 0) throw std::invalid_argument("it has no vertices");
    if (mesh.n_vertices() < 20)
        throw std::invalid_argument("it has " + std::to_string(mesh.n_vertices()) +
                                    " vertices, too few for features (at least 20)");
    icp::PointCloud cloud;
    cloud.points.reserve(mesh.n_vertices());
    if (mesh.n_faces() > 0) {
        std::vector<Eigen::Vector3d> v, n;
        deform::mesh_vertices(mesh, v, n);
        for (size_t i = 0; i < v.size(); ++i) {
            cloud.points.push_back(v[i].cast<float>());
            // An isolated vertex has no face normal: it keeps a placeholder, PCA fixes below.
            cloud.normals.push_back(n[i].allFinite() ? Eigen::Vector3f(n[i].cast<float>())
                                                     : Eigen::Vector3f::Constant(NAN));
        }
    } else {
        for (auto vh : mesh.vertices()) {
            const auto& p = mesh.point(vh);
            const auto& n = mesh.normal(vh);
            cloud.points.emplace_back(p[0], p[1], p[2]);
            cloud.normals.emplace_back(n[0], n[1], n[2]);
        }
    }
    if (!icp::normals_usable(cloud)) {
        if (mesh.n_faces() > 0) {
            // Faces gave normals to most vertices: estimate only the missing ones.
            icp::PointCloud pca = cloud;
            icp::estimate_normals(pca);
            for (size_t i = 0; i < cloud.size(); ++i)
                if (!cloud.normals[i].allFinite()) cloud.normals[i] = pca.normals[i];
        } else {
            icp::estimate_normals(cloud);
        }
    }
    return cloud;
}

std::vector<int> farthest_point_samples(const std::vector<Eigen::Vector3f>& points, int count) {
    const size_t n = points.size();
    std::vector<int> out;
    if (n == 0 || count <= 0) return out;
    if (size_t(count) >= n) {
        out.resize(n);
        for (size_t i = 0; i < n; ++i) out[i] = int(i);
        return out;
    }
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (const auto& p : points) c += p.cast<double>();
    c /= double(n);
    size_t first = 0;
    double best = std::numeric_limits<double>::infinity();
    for (size_t i = 0; i < n; ++i) {
        const double d = (points[i].cast<double>() - c).squaredNorm();
        if (d < best) best = d, first = i;
    }
    std::vector<float> dist(n, std::numeric_limits<float>::infinity());
    size_t next = first;
    out.reserve(size_t(count));
    for (int s = 0; s < count; ++s) {
        out.push_back(int(next));
        const Eigen::Vector3f q = points[next];
        float far = -1;
        size_t arg = 0;
        for (size_t i = 0; i < n; ++i) {
            const float d = (points[i] - q).squaredNorm();
            if (d < dist[i]) dist[i] = d;
            if (dist[i] > far) far = dist[i], arg = i;
        }
        if (far <= 0) break;  // every point coincides with a sample already
        next = arg;
    }
    return out;
}

Eigen::VectorXf spin_image(const icp::PointCloud& cloud, const std::vector<unsigned>& neighbours,
                           const Eigen::Vector3d& p, const Eigen::Vector3d& n, double radius,
                           int bins, double support_cos) {
    const int rows = 2 * bins;  // beta over [-radius, radius)
    Eigen::VectorXf image = Eigen::VectorXf::Zero(bins * rows);
    const double cell = radius / bins;
    for (unsigned k : neighbours) {
        const Eigen::Vector3d x = cloud.points[k].cast<double>();
        if (cloud.has_normals() && n.dot(cloud.normals[k].cast<double>()) < support_cos) continue;
        const Eigen::Vector3d d = x - p;
        const double beta = n.dot(d);
        const double alpha = std::sqrt(std::max(0.0, d.squaredNorm() - beta * beta));
        // Bin centres at (i + 0.5) cell; bilinear weights between the two nearest in each axis.
        const double fa = alpha / cell - 0.5, fb = (beta + radius) / cell - 0.5;
        const int ia = int(std::floor(fa)), ib = int(std::floor(fb));
        const double wa = fa - ia, wb = fb - ib;
        for (int da = 0; da < 2; ++da)
            for (int db = 0; db < 2; ++db) {
                const int a = ia + da, b = ib + db;
                if (a < 0 || a >= bins || b < 0 || b >= rows) continue;
                const double w = (da ? wa : 1 - wa) * (db ? wb : 1 - wb);
                image[a * rows + b] += float(w);
            }
    }
    const float len = image.norm();
    if (len > 0) image /= len;
    return image;
}

namespace {

/// Frame of a sample: normal n, and d the direction in the tangent plane along which the
/// neighbours' normals vary most (the direction of largest curvature); quality lambda1/lambda2
/// of the tangent covariance of the neighbours' normals, 0 where they hardly vary (a flat
/// patch: no direction is distinct). Computed in an orthonormal tangent basis, so that d is
/// exactly tangent and the frame a rotation whatever the normals' round-off.
void sample_frame(const icp::PointCloud& cloud, const std::vector<unsigned>& neighbours,
                  const Eigen::Vector3d& normal, Eigen::Matrix3d& frame, double& quality) {
    const Eigen::Vector3d n = normal.normalized();
    const Eigen::Vector3d u = n.unitOrthogonal(), v = n.cross(u);
    Eigen::Matrix2d C = Eigen::Matrix2d::Zero();
    for (unsigned k : neighbours) {
        const Eigen::Vector3d m = cloud.normals[k].cast<double>();
        const Eigen::Vector2d t(u.dot(m), v.dot(m));
        C += t * t.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(C);
    const Eigen::Vector2d e = es.eigenvectors().col(1);  // largest eigenvalue
    const Eigen::Vector3d d = (e.x() * u + e.y() * v).normalized();
    frame.col(0) = d;
    frame.col(1) = n.cross(d);
    frame.col(2) = n;
    const double l1 = es.eigenvalues()(1), l2 = es.eigenvalues()(0);
    // Normals within ~0.6 degrees of n on average (sin^2 below 1e-4): flat, whatever the
    // round-off of estimated normals (~1e-7 rad) makes of the ratio.
    const double flat = 1e-4 * double(std::max<size_t>(1, neighbours.size()));
    quality = l1 < flat ? 0.0 : l1 / std::max(l2, 1e-12 * l1);
}

}  // namespace

Shape build_shape(icp::PointCloud cloud, const FeatureConfig& config, double diagonal) {
    Shape s;
    s.diagonal = icp::bounding_diagonal(cloud);
    const double scale = diagonal > 0 ? diagonal : s.diagonal;
    s.samples = farthest_point_samples(cloud.points, config.samples);
    s.tree = std::make_unique<icp::KdTreeSearch>(std::move(cloud));
    s.cloud = s.tree->cloud();
    const size_t m = s.samples.size();
    s.frames.resize(m);
    s.frame_quality.resize(m);
    s.spin.resize(m);
    const double support_cos = std::cos(config.support_angle * M_PI / 180.0);
    tbb::parallel_for(size_t(0), m, [&](size_t i) {
        std::vector<unsigned> near;
        const Eigen::Vector3d p = s.point(int(i)), n = s.normal(int(i));
        s.tree->within(p.cast<float>(), float(config.frame_radius * scale), near);
        sample_frame(s.cloud, near, n, s.frames[i], s.frame_quality[i]);
        s.tree->within(p.cast<float>(), float(config.spin_radius * scale), near);
        s.spin[i] = spin_image(s.cloud, near, p, n, config.spin_radius * scale, config.spin_bins,
                               support_cos);
    });
    // Sample spacing: mean distance to the nearest other sample.
    icp::PointCloud sp;
    for (int i : s.samples) sp.points.push_back(s.cloud.points[size_t(i)]);
    if (sp.size() > 1) {
        icp::KdTreeSearch tree(sp);
        double sum = 0;
        for (const auto& p : sp.points) {
            unsigned idx[2];
            float d2[2];
            tree.knn(p, 2, idx, d2);
            sum += std::sqrt(double(d2[1]));
        }
        s.spacing = sum / double(sp.size());
    }
    return s;
}

std::vector<std::vector<int>> match_features(const Shape& a, const Shape& b, int k) {
    const size_t na = a.spin.size(), nb = b.spin.size();
    std::vector<std::vector<int>> out(na);
    if (nb == 0 || k <= 0) return out;
    const int kk = std::min<int>(k, int(nb));
    const int dim = na ? int(a.spin[0].size()) : 0;
    Eigen::MatrixXf B(dim, nb);
    for (size_t j = 0; j < nb; ++j) B.col(Eigen::Index(j)) = b.spin[j];
    tbb::parallel_for(size_t(0), na, [&](size_t i) {
        // |x - y|^2 = 2 - 2 x.y for unit images; empty images (zero) are never similar.
        const Eigen::VectorXf dots = B.transpose() * a.spin[i];
        std::vector<std::pair<float, int>> d(nb);
        for (size_t j = 0; j < nb; ++j) d[j] = {-dots[Eigen::Index(j)], int(j)};
        std::partial_sort(d.begin(), d.begin() + kk, d.end());
        for (int r = 0; r < kk; ++r) out[i].push_back(d[size_t(r)].second);
    });
    return out;
}

}  // namespace vscan::articulate
