#pragma once
/// @brief nanoflann's k-d tree over a std::vector of fixed-size Eigen points (3D clouds, 6D
/// motions): the one adaptor the searches share.
#include <cstddef>
#include <vector>

#include <nanoflann.hpp>

namespace vscan::icp {

/// nanoflann's dataset interface over `*points` (not owned; it must outlive the tree).
template <class Point>
struct VectorAdaptor {
    using Scalar = typename Point::Scalar;
    const std::vector<Point>* points = nullptr;
    [[nodiscard]] size_t kdtree_get_point_count() const { return points->size(); }
    [[nodiscard]] Scalar kdtree_get_pt(size_t i, size_t dim) const {
        return (*points)[i][int(dim)];
    }
    template <class Box>
    bool kdtree_get_bbox(Box&) const {
        return false;  // nanoflann computes the bounding box itself
    }
};

/// Squared Euclidean distances, indices into the vector.
template <class Point>
using KdTree = nanoflann::KDTreeSingleIndexAdaptor<
    nanoflann::L2_Simple_Adaptor<typename Point::Scalar, VectorAdaptor<Point>>,
    VectorAdaptor<Point>, Point::RowsAtCompileTime, unsigned>;

}  // namespace vscan::icp
