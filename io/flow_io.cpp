// Middlebury .flo files (io/flow_io.hpp).
#include "io/flow_io.hpp"

#include <bit>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>

#include "io/file_util.hpp"

namespace vscan {
namespace {

void put_u32(std::string& s, uint32_t v) {
    for (int i = 0; i < 4; ++i) s.push_back(char((v >> (8 * i)) & 0xff));
}
uint32_t get_u32(const std::string& s, size_t at) {
    uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= uint32_t(uint8_t(s[at + i])) << (8 * i);
    return v;
}

constexpr float kFloTag = 202021.25f;
constexpr float kUnknownFlow = 1e10f;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

}  // namespace

void write_flo(const std::string& path, const Image<Eigen::Vector2f>& flow) {
    std::string s;
    s.reserve(12 + flow.size() * 8);
    put_u32(s, std::bit_cast<uint32_t>(kFloTag));
    put_u32(s, uint32_t(flow.width));
    put_u32(s, uint32_t(flow.height));
    for (const auto& v : flow.data) {
        const bool ok = v.allFinite();
        put_u32(s, std::bit_cast<uint32_t>(ok ? v.x() : kUnknownFlow));
        put_u32(s, std::bit_cast<uint32_t>(ok ? v.y() : kUnknownFlow));
    }
    write_file_atomically(path, s);
}

Image<Eigen::Vector2f> read_flo(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw std::runtime_error("read_flo: cannot open " + path);
    const std::string s((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (s.size() < 12 || std::bit_cast<float>(get_u32(s, 0)) != kFloTag)
        throw std::runtime_error("read_flo: " + path + " is not a Middlebury .flo file (bad tag)");
    const auto w = int32_t(get_u32(s, 4)), h = int32_t(get_u32(s, 8));
    if (w <= 0 || h <= 0 || w > (1 << 16) || h > (1 << 16))
        throw std::runtime_error("read_flo: " + path + ": bad size " + std::to_string(w) + "x" +
                                 std::to_string(h));
    if (s.size() != 12 + size_t(w) * size_t(h) * 8)
        throw std::runtime_error("read_flo: " + path + ": " + std::to_string(s.size()) +
                                 " bytes, expected " + std::to_string(12 + size_t(w) * h * 8) +
                                 " for " + std::to_string(w) + "x" + std::to_string(h));
    Image<Eigen::Vector2f> flow(w, h, Eigen::Vector2f::Zero());
    for (size_t i = 0; i < flow.size(); ++i) {
        const float u = std::bit_cast<float>(get_u32(s, 12 + 8 * i));
        const float v = std::bit_cast<float>(get_u32(s, 16 + 8 * i));
        const bool unknown = !(std::abs(u) <= 1e9f) || !(std::abs(v) <= 1e9f);
        flow.data[i] = unknown ? Eigen::Vector2f::Constant(kNaN) : Eigen::Vector2f(u, v);
    }
    return flow;
}

}  // namespace vscan
