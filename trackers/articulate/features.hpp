#pragma once
/// @brief The shapes of articulated registration: a dense point set with normals, a subsample
/// of it spread evenly over the surface, and per sample a local frame and a spin image.
///
/// Spin images (Johnson & Hebert, "Using Spin Images for Efficient Object Recognition in
/// Cluttered 3D Scenes", PAMI 1999) are the descriptor, as in Chang & Zwicker 2008: they depend
/// only on a point, its normal and the surface around it, so they are invariant to the rigid
/// motion of a part, need no mesh (independently sampled point sets compare), and the bilinear
/// binning of a dense neighbourhood normalised to unit length makes them insensitive to the
/// sampling density. The frame (normal, direction of largest normal variation, their cross
/// product) is what turns one feature match into one rigid motion.
#include <memory>
#include <vector>

#include <Eigen/Geometry>

#include "icp/correspondence.hpp"
#include "icp/point_cloud.hpp"
#include "io/mesh.hpp"

namespace vscan::articulate {

struct FeatureConfig {
    int samples = 1500;          ///< subsampled points per shape (farthest-point sampling)
    double spin_radius = 0.08;   ///< spin-image support, fraction of the bounding-box diagonal
    int spin_bins = 8;           ///< radial bins; the elevation gets twice as many
    double support_angle = 60;   ///< neighbours whose normal differs more are left out (deg)
    double frame_radius = 0.03;  ///< neighbourhood of the normal-variation frame, of the diagonal
};

/// One shape: every point with its unit normal, the k-d tree over them, the samples.
struct Shape {
    icp::PointCloud cloud;                    ///< all points, unit normals
    std::unique_ptr<icp::KdTreeSearch> tree;  ///< over cloud
    double diagonal = 0;                      ///< of cloud's bounding box
    std::vector<int> samples;                 ///< indices into cloud
    std::vector<Eigen::Matrix3d> frames;      ///< per sample: columns d, n x d, n
    std::vector<double> frame_quality;        ///< per sample: lambda1 / lambda2 of the frame
    std::vector<Eigen::VectorXf> spin;        ///< per sample: unit-length spin image
    double spacing = 0;                       ///< mean distance of a sample to its nearest
    [[nodiscard]] Eigen::Vector3d point(int sample) const {
        return cloud.points[size_t(samples[size_t(sample)])].cast<double>();
    }
    [[nodiscard]] Eigen::Vector3d normal(int sample) const {
        return cloud.normals[size_t(samples[size_t(sample)])].cast<double>();
    }
};

/// @brief Points and normals of a mesh (area-weighted vertex normals) or point cloud (PCA
/// normals, Hoppe et al. 1992). Throws std::invalid_argument without vertices or with fewer
/// than 20.
[[nodiscard]] icp::PointCloud shape_points(const TriMesh& mesh);

/// @brief Builds the shape: k-d tree, samples, frames, spin images. `diagonal` sets the
/// scale of the radii (the source's, so both shapes use the same lengths); <= 0: its own.
[[nodiscard]] Shape build_shape(icp::PointCloud cloud, const FeatureConfig& config,
                                double diagonal = 0);

/// @brief Evenly spread points: farthest-point sampling (Euclidean) from the point nearest the
/// centroid; all points when there are fewer than `count`.
[[nodiscard]] std::vector<int> farthest_point_samples(const std::vector<Eigen::Vector3f>& points,
                                                      int count);

/// @brief The spin image of point p with normal n over `neighbours` of `cloud`: for each
/// neighbour x within `radius` whose normal is within the support angle, alpha = distance to
/// the normal's line and beta = n . (x - p), bilinearly binned into bins x 2 bins over
/// [0, radius) x [-radius, radius), normalised to unit length (zero when empty).
[[nodiscard]] Eigen::VectorXf spin_image(const icp::PointCloud& cloud,
                                         const std::vector<unsigned>& neighbours,
                                         const Eigen::Vector3d& p, const Eigen::Vector3d& n,
                                         double radius, int bins, double support_cos);

/// @brief For each sample of `a`, the `k` samples of `b` with the most similar spin images
/// (smallest L2 distance), best first: a.samples.size() x k indices into b's samples.
[[nodiscard]] std::vector<std::vector<int>> match_features(const Shape& a, const Shape& b, int k);

}  // namespace vscan::articulate
