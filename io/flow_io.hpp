#pragma once
/// @brief The Middlebury optical-flow file format (.flo; Baker et al. 2011) for the flow fields
/// of icp/flow.hpp (icp::FlowField is this Image<Eigen::Vector2f>).
#include <string>

#include <Eigen/Core>

#include "io/image.hpp"

namespace vscan {

/// @brief Writes a Middlebury .flo file atomically: float 202021.25 ("PIEH"), int32 width,
/// int32 height, then rows of interleaved (u, v) float32, little-endian. Invalid (non-finite)
/// vectors are written as 1e10 (Middlebury's UNKNOWN_FLOW).
void write_flo(const std::string& path, const Image<Eigen::Vector2f>& flow);
/// @brief Reads a Middlebury .flo file; components above 1e9 in magnitude (unknown) become NaN.
/// Throws std::runtime_error naming the file when it is missing, truncated or has a bad tag.
[[nodiscard]] Image<Eigen::Vector2f> read_flo(const std::string& path);

}  // namespace vscan
