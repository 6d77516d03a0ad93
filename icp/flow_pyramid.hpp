#pragma once
/// @brief What the flow solvers (icp/lucas_kanade.cpp, icp/horn_schunck.cpp) share:
/// row-parallel loops, work images reused level by level, Scharr gradients, the Gaussian
/// pyramid and the coarse-to-fine start of each level. Not part of the public interface.
#include <limits>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "icp/flow.hpp"

namespace vscan::icp::flow_detail {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
/// The flow pyramids stop before a level smaller than this on a side: a 12x10 level of a
/// 192x160 image holds only aliased texture, and Horn–Schunck settled there on a wrong flow
/// that the finer levels could not undo (measured).
constexpr int kMinLevelSize = 24;

/// Runs f(y0, y1) over row blocks in parallel.
template <class F>
void parallel_rows(int height, F&& f, int grain = 8) {
    tbb::parallel_for(tbb::blocked_range<int>(0, height, grain),
                      [&](const tbb::blocked_range<int>& r) { f(r.begin(), r.end()); });
}

/// Resizes without reallocating when the capacity suffices: the work images are reserved at
/// the finest size once and reused level by level (fresh pages cost more than the filters).
template <class T>
void reshape(Image<T>& im, int w, int h) {
    im.width = w;
    im.height = h;
    im.data.resize(size_t(w) * h);
}
template <class T>
void reserve(Image<T>& im, size_t n) {
    im.data.reserve(n);
}

/// Throws std::invalid_argument naming `who` unless I and J are non-empty and of equal size.
void check_pair(const GrayImage& I, const GrayImage& J, const char* who);

/// Scharr derivatives, [-1 0 1] ⊗ [3 10 3] / 32: a central difference with cross smoothing,
/// the derivative cv::calcOpticalFlowPyrLK uses; replicated border.
void scharr_gradient(const GrayImage& im, GrayImage& gx, GrayImage& gy);

/// A Gaussian pyramid (gaussian_pyramid) that refers to its finest level instead of copying it.
struct Pyramid {
    const GrayImage* base = nullptr;
    std::vector<GrayImage> coarser;
    Pyramid(const GrayImage& image, int levels, int min_size);
    [[nodiscard]] int levels() const { return 1 + int(coarser.size()); }
    [[nodiscard]] const GrayImage& operator[](int l) const {
        return l == 0 ? *base : coarser[l - 1];
    }
};

/// The start of a pyramid level w x h, coarsest first: `d` becomes zero at the coarsest level
/// (d empty), else the estimate of the coarser level upsampled (fine pixel x samples the coarse
/// field at x / 2, displacements double); `coarse` is work space.
void start_level(FlowField& d, FlowField& coarse, int w, int h);

}  // namespace vscan::icp::flow_detail
