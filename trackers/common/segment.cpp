#include "trackers/common/segment.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace vscan::trackers {

Image<uint8_t> segment_nearest_blob(const DepthImage& depth, const Image<uint8_t>* mask,
                                    const SegmentConfig& config) {
    const int w = depth.width, h = depth.height;
    Image<uint8_t> out(w, h, 0);
    auto usable = [&](float z) { return z > config.min_depth && z < config.max_depth; };
    int count = 0;
    if (mask) {
        if (mask->width != w || mask->height != h)
            throw std::invalid_argument("mask is " + std::to_string(mask->width) + "x" +
                                        std::to_string(mask->height) + ", the depth " +
                                        std::to_string(w) + "x" + std::to_string(h));
        for (size_t i = 0; i < depth.size(); ++i)
            if ((*mask).data[i] && usable(depth.data[i])) out.data[i] = 255, ++count;
        if (count == 0 || count < config.min_pixels) return {};
        return out;
    }
    std::vector<float> z;
    z.reserve(depth.size());
    for (float d : depth.data)
        if (usable(d)) z.push_back(d);
    if (z.empty() || int(z.size()) < config.min_pixels) return {};
    const size_t k = z.size() / 100;
    std::nth_element(z.begin(), z.begin() + long(k), z.end());
    const float nearest = z[k], far = nearest + float(config.band);
    cv::Mat band(h, w, CV_8U, cv::Scalar(0));
    for (int v = 0; v < h; ++v)
        for (int u = 0; u < w; ++u) {
            const float d = depth(u, v);
            if (usable(d) && d <= far) band.at<uint8_t>(v, u) = 255;
        }
    cv::Mat labels;
    const int n = cv::connectedComponents(band, labels, 8, CV_32S);
    // The component holding the nearest pixels (within 1 cm of the percentile).
    std::vector<int> near(size_t(std::max(n, 1)), 0), size(size_t(std::max(n, 1)), 0);
    for (int v = 0; v < h; ++v)
        for (int u = 0; u < w; ++u) {
            const int l = labels.at<int>(v, u);
            if (l <= 0) continue;
            ++size[size_t(l)];
            if (depth(u, v) <= nearest + 0.01f) ++near[size_t(l)];
        }
    int best = -1;
    for (int l = 1; l < n; ++l)
        if (size[size_t(l)] >= config.min_pixels &&
            (best < 0 || near[size_t(l)] > near[size_t(best)]))
            best = l;
    if (best < 0 || near[size_t(best)] == 0) return {};
    for (int v = 0; v < h; ++v)
        for (int u = 0; u < w; ++u)
            if (labels.at<int>(v, u) == best) out(u, v) = 255;
    return out;
}

}  // namespace vscan::trackers
