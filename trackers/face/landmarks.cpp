#include "trackers/face/landmarks.hpp"

#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>

#include "io/file_util.hpp"

namespace vscan::face {
namespace {

/// One value of a landmark line: a finite number or `nan`; false otherwise.
bool parse_value(const std::string& token, double& out) {
    char* end = nullptr;
    const double x = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0' || std::isinf(x)) return false;
    out = x;
    return true;
}

}  // namespace

size_t for_each_content_line(std::istream& in,
                             const std::function<void(const std::string&, size_t)>& line_fn) {
    std::string line;
    size_t number = 0;
    while (std::getline(in, line)) {
        ++number;
        if (!line.empty() && line.back() == '\r') line.pop_back();
        const size_t first = line.find_first_not_of(" \t");
        if (first == std::string::npos || line[first] == '#') continue;
        line_fn(line, number);
    }
    return number;
}

Landmarks2D read_landmarks_file(const std::string& path, int expected) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot open landmark file '" + path + "'");
    Landmarks2D out;
    const size_t lines = for_each_content_line(in, [&](const std::string& line, size_t number) {
        const std::string where = path + ":" + std::to_string(number) + ": ";
        if (int(out.size()) == expected)
            throw std::runtime_error(where + "more landmark lines than the model's " +
                                     std::to_string(expected) + " landmarks");
        std::istringstream s(line);
        std::string a, b, extra;
        if (!(s >> a >> b) || (s >> extra))
            throw std::runtime_error(where + "expected `x y` (pixels) or `nan nan`, found `" +
                                     line + "`");
        Eigen::Vector2d p;
        if (!parse_value(a, p.x())) throw std::runtime_error(where + "`" + a + "` is not a number");
        if (!parse_value(b, p.y())) throw std::runtime_error(where + "`" + b + "` is not a number");
        if (std::isnan(p.x()) != std::isnan(p.y()))
            throw std::runtime_error(where + "`" + line +
                                     "`: a landmark not seen is `nan nan`, both values");
        out.push_back(p);
    });
    if (int(out.size()) != expected)
        throw std::runtime_error(path + ":" + std::to_string(lines + 1) + ": " +
                                 std::to_string(out.size()) +
                                 " landmark lines end the file, the model has " +
                                 std::to_string(expected) + " landmarks");
    return out;
}

void write_landmarks_file(const std::string& path, const Landmarks2D& landmarks) {
    std::string s;
    char buf[64];
    for (const auto& p : landmarks) {
        if (p.allFinite())
            std::snprintf(buf, sizeof buf, "%.3f %.3f\n", p.x(), p.y());
        else
            std::snprintf(buf, sizeof buf, "nan nan\n");
        s += buf;
    }
    write_file_atomically(path, s);
}

Landmarks2D project_landmarks(const BlendshapeRig& rig, const FaceState& state, const Intrinsics& K,
                              const DepthImage& exact_depth, const LandmarkSynthConfig& config,
                              uint64_t seed) {
    std::mt19937_64 rng(seed ^ 0x6c616e646d61726bULL);  // "landmark": apart from depth noise
    std::normal_distribution<double> noise(0.0, 1.0);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    Landmarks2D out;
    for (int v : rig.landmark_vertices) {
        Eigen::Vector3d p = rig.neutral[size_t(v)].cast<double>();
        for (int k = 0; k < state.weights.size() && k < rig.expressions(); ++k)
            p += state.weights[k] * rig.deltas[size_t(k)][size_t(v)].cast<double>();
        for (int j = 0; j < state.identity.size() && j < rig.identities(); ++j)
            p += state.identity[j] * rig.identity_deltas[size_t(j)][size_t(v)].cast<double>();
        const Eigen::Vector3d c = state.pose * (state.scale * p);
        // Noise is drawn for every landmark, seen or not, so that one frame's draws do not
        // depend on what another landmark's visibility was.
        const Eigen::Vector2d n(noise(rng), noise(rng));
        Eigen::Vector2d uv(nan, nan);
        if (c.z() > 0) {
            const Eigen::Vector2d q(K.fx * c.x() / c.z() + K.cx, K.fy * c.y() / c.z() + K.cy);
            const int u = int(std::lround(q.x())), w = int(std::lround(q.y()));
            if (u >= 0 && w >= 0 && u < exact_depth.width && w < exact_depth.height) {
                const float d = exact_depth(u, w);
                if (d > 0 && c.z() <= double(d) + config.depth_tolerance)
                    uv = q + config.noise_px * n;
            }
        }
        out.push_back(uv);
    }
    return out;
}

}  // namespace vscan::face
