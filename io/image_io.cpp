#include "io/image_io.hpp"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/camera.hpp"
#include "io/file_util.hpp"

namespace vscan {

static_assert(sizeof(Rgb8) == 3, "ColorImage pixels must be packed RGB to wrap them in cv::Mat");

namespace {

/// 8192 x 8192: far above any depth sensor, far below what a lying header can make OpenCV
/// allocate (2^30 pixels).
constexpr size_t kMaxPixels = size_t(1) << 26;

uint32_t big_endian_u32(const unsigned char* p) {
    return uint32_t(p[0]) << 24 | uint32_t(p[1]) << 16 | uint32_t(p[2]) << 8 | uint32_t(p[3]);
}

/// imread returns an empty Mat both for a missing and for a corrupt file; say which. The
/// declared size is checked before decoding: OpenCV would allocate up to 2^30 pixels for a
/// header that lies, long before it finds the data missing.
cv::Mat read_image(const std::string& path, int flags, const char* what) {
    std::error_code ec;
    if (!std::filesystem::exists(path, ec)) {
        throw std::runtime_error(std::string(what) + " image '" + path + "' does not exist");
    }
    if (std::filesystem::is_directory(path, ec)) {
        throw std::runtime_error(std::string(what) + " image '" + path + "' is a directory");
    }
    // A FIFO or device (a list naming /dev/stdin) would block or never end.
    if (!std::filesystem::is_regular_file(path, ec)) {
        throw std::runtime_error(std::string(what) + " image '" + path + "' is not a regular file");
    }
    if (std::filesystem::file_size(path, ec) == 0 && !ec) {
        throw std::runtime_error(std::string(what) + " image '" + path + "' is empty (0 bytes)");
    }
    if (const auto size = read_png_size(path)) {
        if (size->width <= 0 || size->height <= 0 || size->width > kMaxImageSide ||
            size->height > kMaxImageSide ||
            size_t(size->width) * size_t(size->height) > kMaxPixels) {
            throw std::runtime_error(
                std::string(what) + " image '" + path + "' declares " +
                std::to_string(size->width) + "x" + std::to_string(size->height) +
                " pixels (each side must be in 1.." + std::to_string(kMaxImageSide) + ", at most " +
                std::to_string(kMaxPixels) + " pixels); not decoding it");
        }
    }
    cv::Mat image = cv::imread(path, flags);
    if (image.empty()) {
        throw std::runtime_error("cannot decode " + std::string(what) + " image '" + path + "'");
    }
    return image;
}

cv::Mat read_depth_mat(const std::string& path) {
    cv::Mat raw = read_image(path, cv::IMREAD_UNCHANGED, "depth");
    if (raw.type() != CV_16UC1) {
        throw std::runtime_error(
            "depth image '" + path + "' is not 16-bit single channel (OpenCV type " +
            std::to_string(raw.type()) + ", " + std::to_string(raw.channels()) + " channels)");
    }
    return raw;
}

/// 0 is "no measurement" in TUM; 7-Scenes also marks invalid pixels with 65535.
inline float to_metres(uint16_t raw, float scale) {
    return (raw == 0 || raw == 65535) ? 0.0f : float(raw) * scale;
}

void write_png(const std::string& path, const cv::Mat& image) {
    std::vector<uchar> bytes;
    if (!cv::imencode(".png", image, bytes)) {
        throw std::runtime_error("cannot encode PNG '" + path + "'");
    }
    write_file_atomically(path, std::string(bytes.begin(), bytes.end()));
}

}  // namespace

std::optional<ImageSize> read_png_size(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("cannot open image '" + path + "'");
    // PNG: 8-byte signature, then the IHDR chunk (length 13, "IHDR", width, height: big endian).
    unsigned char header[24] = {};
    in.read(reinterpret_cast<char*>(header), sizeof header);
    static const unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
    if (in.gcount() < 8 || std::memcmp(header, kSignature, 8) != 0) return std::nullopt;
    if (in.gcount() < std::streamsize(sizeof header) || std::memcmp(header + 12, "IHDR", 4) != 0) {
        throw std::runtime_error("PNG image '" + path + "' has no IHDR header (truncated?)");
    }
    const uint32_t w = big_endian_u32(header + 16), h = big_endian_u32(header + 20);
    // The PNG spec caps each side at 2^31 - 1; anything above is corrupt, report it as 0.
    ImageSize size;
    size.width = w > 0x7fffffffu ? 0 : int(w);
    size.height = h > 0x7fffffffu ? 0 : int(h);
    return size;
}

Image<uint16_t> read_png16(const std::string& path) {
    const cv::Mat raw = read_depth_mat(path);
    Image<uint16_t> image(raw.cols, raw.rows);
    for (int v = 0; v < raw.rows; ++v) {
        const uint16_t* in = raw.ptr<uint16_t>(v);
        std::copy(in, in + raw.cols, image.row(v));
    }
    return image;
}

void write_png16(const std::string& path, const Image<uint16_t>& image) {
    const cv::Mat raw(image.height, image.width, CV_16UC1,
                      const_cast<uint16_t*>(image.data.data()));
    write_png(path, raw);
}

ColorImage read_rgb(const std::string& path) {
    // IMREAD_COLOR expands grayscale and drops alpha: the result is always CV_8UC3 BGR.
    const cv::Mat bgr =
        read_image(path, cv::IMREAD_COLOR | cv::IMREAD_IGNORE_ORIENTATION, "colour");
    ColorImage image(bgr.cols, bgr.rows, Rgb8::Zero());
    cv::Mat rgb(bgr.rows, bgr.cols, CV_8UC3, image.data.data());
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    return image;
}

void write_rgb_png(const std::string& path, const ColorImage& image) {
    const cv::Mat rgb(image.height, image.width, CV_8UC3, const_cast<Rgb8*>(image.data.data()));
    cv::Mat bgr;  // OpenCV encodes BGR
    cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
    write_png(path, bgr);
}

DepthImage depth_from_raw(const Image<uint16_t>& raw, double depth_scale) {
    DepthImage depth(raw.width, raw.height);
    const float scale = float(1.0 / depth_scale);
    for (size_t i = 0; i < raw.size(); ++i) depth.data[i] = to_metres(raw.data[i], scale);
    return depth;
}

DepthImage read_depth(const std::string& path, double depth_scale) {
    const cv::Mat raw = read_depth_mat(path);
    DepthImage depth(raw.cols, raw.rows);
    const float scale = float(1.0 / depth_scale);
    for (int v = 0; v < raw.rows; ++v) {
        const uint16_t* in = raw.ptr<uint16_t>(v);
        float* out = depth.row(v);
        for (int u = 0; u < raw.cols; ++u) out[u] = to_metres(in[u], scale);
    }
    return depth;
}

Image<uint16_t> depth_to_raw(const DepthImage& depth, double depth_scale) {
    Image<uint16_t> raw(depth.width, depth.height);
    for (size_t i = 0; i < depth.size(); ++i) {
        const double units = std::round(double(depth.data[i]) * depth_scale);
        raw.data[i] = (std::isfinite(units) && units > 0 && units < 65535.0) ? uint16_t(units) : 0;
    }
    return raw;
}

}  // namespace vscan
