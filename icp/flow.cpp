// The shared parts of the 2D registration (icp/flow.hpp, icp/flow_pyramid.hpp): pyramid,
// gradients, warping, flow statistics.
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "icp/flow_pyramid.hpp"

namespace vscan::icp {
namespace flow_detail {
namespace {

/// Blur with [1 4 6 4 1] / 16 and keep the even pixels (cv::pyrDown, replicated border).
GrayImage pyr_down(const GrayImage& in) {
    static constexpr float k[5] = {1.0f / 16, 4.0f / 16, 6.0f / 16, 4.0f / 16, 1.0f / 16};
    const int w = in.width, h = in.height;
    const int wo = (w + 1) / 2, ho = (h + 1) / 2;
    GrayImage tmp(wo, h), out(wo, ho);
    parallel_rows(h, [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y) {
            const float* src = in.row(y);
            float* dst = tmp.row(y);
            for (int i = 0; i < wo; ++i) {
                float s = 0.0f;
                for (int a = 0; a < 5; ++a) s += k[a] * src[std::clamp(2 * i + a - 2, 0, w - 1)];
                dst[i] = s;
            }
        }
    });
    parallel_rows(ho, [&](int y0, int y1) {
        for (int j = y0; j < y1; ++j) {
            float* dst = out.row(j);
            std::fill(dst, dst + wo, 0.0f);
            for (int b = 0; b < 5; ++b) {
                const float* src = tmp.row(std::clamp(2 * j + b - 2, 0, h - 1));
                for (int i = 0; i < wo; ++i) dst[i] += k[b] * src[i];
            }
        }
    });
    return out;
}

/// Flow of level l + 1 into `fine` (level l, w x h): fine pixel x samples the coarse field at
/// x / 2, and displacements double.
void upsample_flow(const FlowField& coarse, int w, int h, FlowField& fine) {
    reshape(fine, w, h);
    parallel_rows(h, [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y)
            for (int x = 0; x < w; ++x)
                fine(x, y) = 2.0f * bilinear_clamped(coarse, 0.5f * x, 0.5f * y);
    });
}

}  // namespace

void check_pair(const GrayImage& I, const GrayImage& J, const char* who) {
    if (I.empty() || J.empty() || I.width != J.width || I.height != J.height)
        throw std::invalid_argument(
            std::string(who) + ": images must be non-empty and of equal size (" +
            std::to_string(I.width) + "x" + std::to_string(I.height) + " vs " +
            std::to_string(J.width) + "x" + std::to_string(J.height) + ")");
}

void scharr_gradient(const GrayImage& im, GrayImage& gx, GrayImage& gy) {
    const int w = im.width, h = im.height;
    reshape(gx, w, h);
    reshape(gy, w, h);
    parallel_rows(h, [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y) {
            const float* rm = im.row(std::max(y - 1, 0));
            const float* r = im.row(y);
            const float* rp = im.row(std::min(y + 1, h - 1));
            float* ox = gx.row(y);
            float* oy = gy.row(y);
            for (int x = 0; x < w; ++x) {
                const int xm = std::max(x - 1, 0), xp = std::min(x + 1, w - 1);
                ox[x] = (3.0f * (rm[xp] - rm[xm]) + 10.0f * (r[xp] - r[xm]) +
                         3.0f * (rp[xp] - rp[xm])) *
                        (1.0f / 32.0f);
                oy[x] = (3.0f * (rp[xm] - rm[xm]) + 10.0f * (rp[x] - rm[x]) +
                         3.0f * (rp[xp] - rm[xp])) *
                        (1.0f / 32.0f);
            }
        }
    });
}

Pyramid::Pyramid(const GrayImage& image, int levels, int min_size) : base(&image) {
    for (const GrayImage* last = base; 1 + int(coarser.size()) < levels; last = &coarser.back()) {
        if ((last->width + 1) / 2 < min_size || (last->height + 1) / 2 < min_size) break;
        coarser.push_back(pyr_down(*last));
    }
}

void start_level(FlowField& d, FlowField& coarse, int w, int h) {
    if (d.empty()) {
        reshape(d, w, h);
        std::fill(d.data.begin(), d.data.end(), Eigen::Vector2f::Zero());
    } else {
        std::swap(d, coarse);
        upsample_flow(coarse, w, h, d);
    }
}

}  // namespace flow_detail

using namespace flow_detail;

std::vector<GrayImage> gaussian_pyramid(const GrayImage& image, int levels, int min_size) {
    std::vector<GrayImage> pyramid;
    if (image.empty()) return pyramid;
    const Pyramid p(image, levels, min_size);
    for (int l = 0; l < p.levels(); ++l) pyramid.push_back(p[l]);
    return pyramid;
}

GrayImage warp_image(const GrayImage& image, const FlowField& flow) {
    if (image.width != flow.width || image.height != flow.height)
        throw std::invalid_argument("warp_image: image and flow sizes differ");
    GrayImage out(image.width, image.height);
    parallel_rows(image.height, [&](int y0, int y1) {
        for (int y = y0; y < y1; ++y)
            for (int x = 0; x < image.width; ++x) {
                const Eigen::Vector2f& d = flow(x, y);
                out(x, y) = sample_bilinear(image, float(x) + d.x(), float(y) + d.y());
            }
    });
    return out;
}

FlowStats flow_stats(const FlowField& flow) {
    FlowStats s;
    double sum = 0;
    for (const auto& v : flow.data) {
        if (!v.allFinite()) continue;
        const double m = v.cast<double>().norm();
        sum += m;
        s.max_magnitude = std::max(s.max_magnitude, m);
        ++s.valid;
    }
    if (s.valid) s.mean_magnitude = sum / double(s.valid);
    return s;
}

double mean_endpoint_error(const FlowField& estimate, const FlowField& truth, int border) {
    if (estimate.width != truth.width || estimate.height != truth.height)
        throw std::invalid_argument("mean_endpoint_error: flow sizes differ");
    double sum = 0;
    size_t n = 0;
    for (int y = border; y < estimate.height - border; ++y)
        for (int x = border; x < estimate.width - border; ++x) {
            const auto& a = estimate(x, y);
            const auto& b = truth(x, y);
            if (!a.allFinite() || !b.allFinite()) continue;
            sum += (a - b).cast<double>().norm();
            ++n;
        }
    return n ? sum / double(n) : std::numeric_limits<double>::quiet_NaN();
}

}  // namespace vscan::icp
