#include "trackers/hand/hand_io.hpp"

#include <cmath>
#include <fstream>
#include <iomanip>
#include <sstream>
#include <stdexcept>

#include <opencv2/imgcodecs.hpp>

#include "io/file_util.hpp"

namespace vscan::hand {
namespace {

std::runtime_error line_error(const std::string& path, size_t line, const std::string& what) {
    return std::runtime_error(path + ":" + std::to_string(line) + ": " + what);
}

/// Comma- or whitespace-separated numbers of one line; false on anything that is not a number.
bool parse_numbers(const std::string& line, char separator, std::vector<double>& out) {
    out.clear();
    std::string token;
    std::istringstream s(line);
    auto take = [&](const std::string& t) {
        if (t.empty()) return true;
        char* end = nullptr;
        const double v = std::strtod(t.c_str(), &end);
        if (end != t.c_str() + t.size() || !std::isfinite(v)) return false;
        out.push_back(v);
        return true;
    };
    if (separator == ' ') {
        while (s >> token)
            if (!take(token)) return false;
        return true;
    }
    while (std::getline(s, token, separator)) {
        while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
        while (!token.empty() && token.front() == ' ') token.erase(token.begin());
        if (token.empty() || !take(token)) return false;
    }
    return true;
}

std::ifstream open(const std::string& path, const char* what) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot open " + std::string(what) + " '" + path + "'");
    return in;
}

/// Reads a CSV with a header row of `columns` entries; calls row(values) per data row.
template <class Fn>
void read_csv(const std::string& path, const char* what, size_t columns, const Fn& row) {
    std::ifstream in = open(path, what);
    std::string line;
    size_t number = 0;
    bool header = true;
    std::vector<double> values;
    while (std::getline(in, line)) {
        ++number;
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        if (header) {
            header = false;
            if (line.rfind("timestamp", 0) == 0) continue;
            throw line_error(path, number, "expected a header row starting with `timestamp`");
        }
        if (!parse_numbers(line, ',', values))
            throw line_error(path, number, "expected comma-separated numbers");
        if (values.size() != columns)
            throw line_error(path, number,
                             "expected " + std::to_string(columns) + " values, found " +
                                 std::to_string(values.size()));
        row(values);
    }
    if (header) throw std::runtime_error(path + ": empty " + what);
}

}  // namespace

std::vector<Posture> read_postures(const std::string& path) {
    std::ifstream in = open(path, "postures");
    std::vector<Posture> out;
    std::string line;
    size_t number = 0;
    std::vector<double> values;
    while (std::getline(in, line)) {
        ++number;
        if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
        if (!parse_numbers(line, ' ', values)) throw line_error(path, number, "expected numbers");
        if (values.size() != size_t(kPoseDim))
            throw line_error(
                path, number,
                "expected 26 values a posture, found " + std::to_string(values.size()));
        out.push_back(Eigen::Map<const Posture>(values.data()));
    }
    if (out.empty()) throw std::runtime_error(path + ": no postures");
    return out;
}

void write_poses_csv(const std::string& path, const PoseTrack& track) {
    std::ostringstream s;
    s << "timestamp";
    for (const auto& n : parameter_names()) s << ',' << n;
    s << '\n' << std::setprecision(9);
    for (size_t i = 0; i < track.poses.size(); ++i) {
        s << std::fixed << std::setprecision(6) << track.timestamps[i] << std::defaultfloat
          << std::setprecision(9);
        const auto p = track.poses[i].parameters();
        for (int k = 0; k < kPoseDim; ++k) s << ',' << p[k];
        s << '\n';
    }
    write_file_atomically(path, s.str());
}

PoseTrack read_poses_csv(const std::string& path) {
    PoseTrack t;
    read_csv(path, "poses", 1 + kPoseDim, [&](const std::vector<double>& v) {
        t.timestamps.push_back(v[0]);
        t.poses.push_back(HandPose::from_parameters(Eigen::Map<const Posture>(v.data() + 1)));
    });
    return t;
}

void write_joints_csv(const std::string& path, const JointTrack& track) {
    std::ostringstream s;
    s << "timestamp";
    for (const auto& n : joint_names()) s << ',' << n << "_x," << n << "_y," << n << "_z";
    s << '\n';
    for (size_t i = 0; i < track.joints.size(); ++i) {
        s << std::fixed << std::setprecision(6) << track.timestamps[i];
        for (const auto& j : track.joints[i])
            s << std::setprecision(6) << ',' << j.x() << ',' << j.y() << ',' << j.z();
        s << '\n';
    }
    write_file_atomically(path, s.str());
}

JointTrack read_joints_csv(const std::string& path) {
    JointTrack t;
    read_csv(path, "joints", 1 + 3 * kJointCount, [&](const std::vector<double>& v) {
        t.timestamps.push_back(v[0]);
        std::vector<Eigen::Vector3d> j(static_cast<size_t>(kJointCount));
        for (int k = 0; k < kJointCount; ++k)
            j[size_t(k)] = {v[1 + 3 * k], v[2 + 3 * k], v[3 + 3 * k]};
        t.joints.push_back(std::move(j));
    });
    return t;
}

Image<uint8_t> read_mask(const std::string& path) {
    const cv::Mat m = cv::imread(path, cv::IMREAD_UNCHANGED);
    if (m.empty()) throw std::runtime_error("cannot read mask '" + path + "'");
    if (m.channels() != 1 || m.depth() != CV_8U)
        throw std::runtime_error("mask '" + path + "' must be an 8-bit single-channel PNG");
    Image<uint8_t> out(m.cols, m.rows);
    for (int v = 0; v < m.rows; ++v)
        for (int u = 0; u < m.cols; ++u) out(u, v) = m.at<uint8_t>(v, u);
    return out;
}

void write_mask(const std::string& path, const Image<uint8_t>& mask) {
    cv::Mat m(mask.height, mask.width, CV_8U);
    for (int v = 0; v < mask.height; ++v)
        for (int u = 0; u < mask.width; ++u) m.at<uint8_t>(v, u) = mask(u, v);
    write_atomically(path, [&](const std::string& tmp) {
        if (!cv::imwrite(tmp + ".png", m))
            throw std::runtime_error("cannot write mask '" + path + "'");
        if (std::rename((tmp + ".png").c_str(), tmp.c_str()) != 0)
            throw std::runtime_error("cannot write mask '" + path + "'");
    });
}

}  // namespace vscan::hand
