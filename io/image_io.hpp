#pragma once
/// @brief PNG / JPEG decode and encode for the shared Image types (OpenCV stays inside io/).
#include <cstdint>
#include <optional>
#include <string>

#include "io/image.hpp"

namespace vscan {

struct ImageSize {
    int width = 0, height = 0;
};
/// The size a PNG declares in its IHDR header, read without decoding; std::nullopt when the
/// file is not a PNG (no PNG signature). Throws std::runtime_error naming the file when it
/// cannot be opened or the header is cut short. A side above 2^31 - 1 is reported as 0.
[[nodiscard]] std::optional<ImageSize> read_png_size(const std::string& path);

/// Raw 16-bit single-channel image (TUM / 7-Scenes depth PNG), unscaled. Throws
/// std::runtime_error naming the file when it is missing, empty, corrupt, of another pixel type
/// or declares a side over kMaxImageSide (io/camera.hpp; checked before decoding).
[[nodiscard]] Image<uint16_t> read_png16(const std::string& path);
/// Writes a 16-bit single-channel PNG atomically.
void write_png16(const std::string& path, const Image<uint16_t>& image);

/// Any 8-bit colour or grayscale image (PNG, JPEG, ...) as RGB; grayscale is expanded.
/// Throws std::runtime_error naming the file when it is missing or cannot be decoded.
[[nodiscard]] ColorImage read_rgb(const std::string& path);
/// Writes an 8-bit RGB PNG atomically.
void write_rgb_png(const std::string& path, const ColorImage& image);

/// Raw depth units to metres: raw / depth_scale; 0 and 65535 (7-Scenes) are invalid → 0.
[[nodiscard]] DepthImage depth_from_raw(const Image<uint16_t>& raw, double depth_scale);
/// read_png16 + depth_from_raw in one pass (no intermediate raw image).
[[nodiscard]] DepthImage read_depth(const std::string& path, double depth_scale);
/// Metres to raw units (rounded); invalid, non-positive or unrepresentable depth (≥ 65535
/// units) becomes 0, so it reads back as invalid rather than as a clamped wrong distance.
[[nodiscard]] Image<uint16_t> depth_to_raw(const DepthImage& depth, double depth_scale);

}  // namespace vscan
