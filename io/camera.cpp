#include "io/camera.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "io/file_util.hpp"

namespace vscan {

namespace {

struct Preset {
    std::string_view name;
    double fx, fy, cx, cy;
    bool color_registered;  ///< colour pixel (u, v) sees what depth pixel (u, v) measures
};

// TUM values from the benchmark's "ROS default" / per-sensor calibration page; ICL-NUIM from
// Handa et al. 2014; 7-Scenes' nominal depth intrinsics. All are 640x480. TUM's depth images
// are registered to the colour camera by the OpenNI driver, ICL-NUIM renders both from one
// camera; 7-Scenes' colour and depth come from the Kinect's two cameras, unregistered.
constexpr std::array<Preset, 6> kPresets{{
    {"tum-fr1", 517.3, 516.5, 318.6, 255.3, true},
    {"tum-fr2", 520.9, 521.0, 325.1, 249.7, true},
    {"tum-fr3", 535.4, 539.2, 320.1, 247.6, true},
    // ICL-NUIM states fy = -480: its camera's y axis points up, and its ground truth is in that
    // frame (Intrinsics::axis_signs).
    {"icl-nuim", 481.20, -480.0, 319.5, 239.5, true},
    {"ros-default", 525.0, 525.0, 319.5, 239.5, true},
    {"7scenes", 585.0, 585.0, 320.0, 240.0, false},
}};

std::string lowercase(std::string_view s) {
    std::string out(s);
    std::transform(out.begin(), out.end(), out.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    return out;
}

/// `token` occurs in `s` delimited by non-alphanumerics (so "fr1" matches "tum_fr1_rpy" but
/// not "fr10").
bool contains_token(const std::string& s, std::string_view token) {
    for (size_t pos = s.find(token); pos != std::string::npos; pos = s.find(token, pos + 1)) {
        const bool left = pos == 0 || !std::isalnum((unsigned char)s[pos - 1]);
        const size_t end = pos + token.size();
        const bool right = end == s.size() || !std::isalnum((unsigned char)s[end]);
        if (left && right) return true;
    }
    return false;
}

std::string_view trim(std::string_view s) {
    while (!s.empty() && std::isspace((unsigned char)s.front())) s.remove_prefix(1);
    while (!s.empty() && std::isspace((unsigned char)s.back())) s.remove_suffix(1);
    return s;
}

}  // namespace

std::optional<Intrinsics> camera_preset(std::string_view name) {
    const std::string key = lowercase(trim(name));
    for (const Preset& p : kPresets) {
        if (p.name == key) {
            Intrinsics k;
            k.fx = p.fx;
            k.fy = p.fy;
            k.cx = p.cx;
            k.cy = p.cy;
            k.width = 640;
            k.height = 480;
            return k;
        }
    }
    return std::nullopt;
}

bool camera_color_registered(std::string_view name) {
    const std::string key = lowercase(trim(name));
    for (const Preset& p : kPresets) {
        if (p.name == key) return p.color_registered;
    }
    return true;
}

std::string camera_preset_names() {
    std::string names;
    for (const Preset& p : kPresets) {
        if (!names.empty()) names += ", ";
        names += p.name;
    }
    return names;
}

std::optional<std::string> detect_camera_preset(std::string_view directory) {
    // Basename of the directory, ignoring trailing slashes ("data/rgbd_dataset_freiburg1_xyz/").
    while (directory.size() > 1 && directory.back() == '/') directory.remove_suffix(1);
    const size_t slash = directory.find_last_of('/');
    const std::string base =
        lowercase(slash == std::string_view::npos ? directory : directory.substr(slash + 1));
    for (const char* fr : {"1", "2", "3"}) {
        const std::string suffix(fr);
        if (base.find("freiburg" + suffix) != std::string::npos ||
            contains_token(base, "fr" + suffix)) {
            return "tum-fr" + suffix;
        }
    }
    if (base.find("7scenes") != std::string::npos ||
        base.find("sevenscenes") != std::string::npos) {
        return "7scenes";
    }
    if (base.find("icl-nuim") != std::string::npos || base.find("icl_nuim") != std::string::npos ||
        base.find("iclnuim") != std::string::npos) {
        return "icl-nuim";
    }
    return std::nullopt;
}

Intrinsics parse_intrinsics(std::string_view text, int width, int height) {
    std::string quoted;  // built by append: GCC 12 warns (-Wrestrict) on "'" + std::string(...)
    quoted.append("'").append(text).append("'");
    double values[6];
    int count = 0;
    std::string_view rest = text;
    while (true) {
        const size_t comma = rest.find(',');
        const std::string_view field = trim(rest.substr(0, comma));
        if (count == 6) {
            throw std::invalid_argument("intrinsics " + quoted +
                                        ": expected 4 comma-separated values fx,fy,cx,cy "
                                        "(or 6: fx,fy,cx,cy,width,height)");
        }
        std::string_view number = field;
        if (!number.empty() && number.front() == '+') number.remove_prefix(1);
        double value = 0;
        const auto [end, ec] = std::from_chars(number.data(), number.data() + number.size(), value);
        if (field.empty() || ec != std::errc() || end != number.data() + number.size()) {
            throw std::invalid_argument("intrinsics " + quoted + ": '" + std::string(field) +
                                        "' is not a number");
        }
        if (!std::isfinite(value)) {
            throw std::invalid_argument("intrinsics " + quoted + ": '" + std::string(field) +
                                        "' is not finite");
        }
        values[count++] = value;
        if (comma == std::string_view::npos) break;
        rest = rest.substr(comma + 1);
    }
    if (count != 4 && count != 6) {
        throw std::invalid_argument("intrinsics " + quoted +
                                    ": expected 4 values fx,fy,cx,cy (or 6: "
                                    "fx,fy,cx,cy,width,height), got " +
                                    std::to_string(count));
    }
    if (values[0] == 0 || values[1] == 0) {
        throw std::invalid_argument("intrinsics " + quoted +
                                    ": focal lengths must be non-zero (positive, or negative for a "
                                    "camera whose axis points the other way, as ICL-NUIM's fy)");
    }
    if (count == 6) {
        // Checked as doubles first: a huge value must not overflow the int conversion (UB).
        for (int i = 4; i < 6; ++i) {
            if (values[i] != std::floor(values[i]) || values[i] < 1 || values[i] > kMaxImageSide) {
                throw std::invalid_argument(
                    "intrinsics " + quoted + ": image size '" + std::to_string(values[i]) +
                    "' is not a whole number in 1.." + std::to_string(kMaxImageSide));
            }
        }
        width = int(values[4]);
        height = int(values[5]);
    }
    if (width <= 0 || height <= 0 || width > kMaxImageSide || height > kMaxImageSide) {
        throw std::invalid_argument("intrinsics " + quoted + ": image size " +
                                    std::to_string(width) + "x" + std::to_string(height) +
                                    " is not in 1.." + std::to_string(kMaxImageSide));
    }
    Intrinsics k;
    k.fx = values[0];
    k.fy = values[1];
    k.cx = values[2];
    k.cy = values[3];
    k.width = width;
    k.height = height;
    return k;
}

void write_camera_file(const std::string& path, const Intrinsics& K) {
    std::ostringstream text;
    text << K.fx << ' ' << K.fy << ' ' << K.cx << ' ' << K.cy << ' ' << K.width << ' ' << K.height
         << '\n';
    write_file_atomically(path, text.str());
}

std::optional<Intrinsics> read_camera_file(const std::string& path) {
    std::ifstream in(path);
    if (!in) return std::nullopt;
    Intrinsics K;
    if (!(in >> K.fx >> K.fy >> K.cx >> K.cy >> K.width >> K.height) || !K.is_valid())
        throw std::runtime_error(path + ":1: expected `fx fy cx cy width height`");
    return K;
}

}  // namespace vscan
