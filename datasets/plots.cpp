#include "datasets/plots.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>
#include <numeric>
#include <stdexcept>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "io/file_util.hpp"

namespace vscan::eval {
namespace {

// OpenCV draws in BGR.
cv::Scalar bgr(int r, int g, int b) { return {double(b), double(g), double(r)}; }
cv::Scalar bgr(const unsigned char c[3]) { return bgr(c[0], c[1], c[2]); }

const cv::Scalar kWhite = bgr(255, 255, 255), kText = bgr(30, 30, 30), kAxis = bgr(90, 90, 90),
                 kGrid = bgr(228, 228, 228), kDifference = bgr(240, 160, 160),
                 kRmse = bgr(200, 30, 30);
// matplotlib's tab10, the palette readers of evaluation plots are used to.
const std::array<cv::Scalar, 8> kPalette = {
    bgr(31, 119, 180),  bgr(255, 127, 14), bgr(44, 160, 44),   bgr(214, 39, 40),
    bgr(148, 103, 189), bgr(140, 86, 75),  bgr(227, 119, 194), bgr(127, 127, 127)};

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kTickFont = 0.5, kLabelFont = 0.6, kTitleFont = 0.75;
// Fractional pixel coordinates for antialiased lines: cv's `shift` (4 bits = 1/16 px).
constexpr int kShift = 4;
constexpr double kSub = 1 << kShift;

/// A step of 1, 2 or 5 × 10^k giving about `target` intervals over `range` (Heckbert's
/// "nice numbers", Graphics Gems 1990).
double nice_step(double range, int target) {
    const double raw = range / target;
    const double magnitude = std::pow(10.0, std::floor(std::log10(raw)));
    const double f = raw / magnitude;
    return (f < 1.5 ? 1.0 : f < 3.0 ? 2.0 : f < 7.0 ? 5.0 : 10.0) * magnitude;
}

/// Widens an empty or degenerate range so that it can be drawn.
void widen_degenerate(double& lo, double& hi) {
    if (hi > lo) return;
    const double half = std::abs(lo) > 0 ? 0.1 * std::abs(lo) : 0.5;
    lo -= half;
    hi += half;
}

/// Rounds [lo, hi] outward to multiples of a nice step.
void nice_range(double& lo, double& hi, int target) {
    widen_degenerate(lo, hi);
    const double step = nice_step(hi - lo, target);
    lo = std::floor(lo / step + 1e-9) * step;
    hi = std::ceil(hi / step - 1e-9) * step;
}

struct LegendEntry {
    std::string label;
    cv::Scalar color;
    enum Kind { kLine, kDashed, kFill } kind = kLine;
};

/// One set of axes on a white canvas: data → pixel mapping, grid with tick labels, axis labels,
/// title, polylines and a legend placed in the corner that hides the fewest data points.
class Figure {
  public:
    Figure(const PlotStyle& style, std::string xlabel, std::string ylabel)
        : img_(std::max(style.height, 200), std::max(style.width, 300), CV_8UC3, kWhite),
          title_(style.title),
          xlabel_(std::move(xlabel)),
          ylabel_(std::move(ylabel)) {
        area_ = cv::Rect(90, 60, img_.cols - 90 - 30, img_.rows - 60 - 70);
    }

    [[nodiscard]] const cv::Rect& area() const { return area_; }

    void set_range(double x0, double x1, double y0, double y1) {
        widen_degenerate(x0, x1);
        widen_degenerate(y0, y1);
        x0_ = x0, x1_ = x1, y0_ = y0, y1_ = y1;
    }

    /// Grows the smaller range about its centre so one metre is as long on both axes.
    void equal_aspect() {
        const double sx = area_.width / (x1_ - x0_), sy = area_.height / (y1_ - y0_);
        if (sx > sy) {
            const double c = 0.5 * (x0_ + x1_), h = 0.5 * area_.width / sy;
            x0_ = c - h, x1_ = c + h;
        } else {
            const double c = 0.5 * (y0_ + y1_), h = 0.5 * area_.height / sx;
            y0_ = c - h, y1_ = c + h;
        }
    }

    [[nodiscard]] cv::Point2d to_px(double x, double y) const {
        return {area_.x + (x - x0_) / (x1_ - x0_) * area_.width,
                area_.y + area_.height - (y - y0_) / (y1_ - y0_) * area_.height};
    }

    void draw_axes() {
        draw_ticks(true);
        draw_ticks(false);
        cv::rectangle(img_, area_, kAxis, 1);
        text_centered(xlabel_, area_.x + area_.width / 2, img_.rows - 22, kLabelFont, 1);
        draw_vertical_label(ylabel_);
        if (!title_.empty()) text_centered(title_, img_.cols / 2, 38, kTitleFont, 2);
    }

    void polyline(const std::vector<cv::Point2d>& pts, const cv::Scalar& color, int thickness) {
        if (pts.size() < 2) return;
        std::vector<cv::Point> p;
        p.reserve(pts.size());
        for (const auto& q : pts) p.push_back(fixed(q));
        cv::polylines(img_, p, false, color, thickness, cv::LINE_AA, kShift);
        remember(pts);
    }

    void segment(const cv::Point2d& a, const cv::Point2d& b, const cv::Scalar& color,
                 int thickness) {
        cv::line(img_, fixed(a), fixed(b), color, thickness, cv::LINE_AA, kShift);
    }

    void dashed(const cv::Point2d& a, const cv::Point2d& b, const cv::Scalar& color,
                int thickness) {
        const double len = cv::norm(b - a);
        constexpr double kDash = 10, kGap = 6;
        for (double s = 0; s < len; s += kDash + kGap) {
            const double e = std::min(len, s + kDash);
            segment(a + (b - a) * (s / len), a + (b - a) * (e / len), color, thickness);
        }
    }

    void fill(const std::vector<cv::Point2d>& polygon, const cv::Scalar& color) {
        std::vector<cv::Point> p;
        for (const auto& q : polygon) p.push_back(fixed(q));
        const std::vector<std::vector<cv::Point>> polys = {p};
        cv::fillPoly(img_, polys, color, cv::LINE_AA, kShift);
        remember(polygon);
    }

    void dot(const cv::Point2d& c, int radius, const cv::Scalar& color) {
        cv::circle(img_, fixed(c), radius * int(kSub), color, cv::FILLED, cv::LINE_AA, kShift);
        cv::circle(img_, fixed(c), radius * int(kSub), kText, 1, cv::LINE_AA, kShift);
    }

    void legend(const std::vector<LegendEntry>& entries) {
        if (entries.empty()) return;
        constexpr int kPad = 10, kRow = 24, kSwatch = 34;
        int text_w = 0;
        for (const auto& e : entries)
            text_w = std::max(text_w, cv::getTextSize(e.label, kFont, kTickFont, 1, nullptr).width);
        const int w = kPad * 3 + kSwatch + text_w, h = kPad * 2 + kRow * int(entries.size()) - 6;
        // The corner whose box covers the fewest drawn data points.
        const std::array<cv::Rect, 4> corners = {
            cv::Rect(area_.x + area_.width - w - 10, area_.y + 10, w, h),
            cv::Rect(area_.x + 10, area_.y + 10, w, h),
            cv::Rect(area_.x + area_.width - w - 10, area_.y + area_.height - h - 10, w, h),
            cv::Rect(area_.x + 10, area_.y + area_.height - h - 10, w, h)};
        cv::Rect box = corners[0];
        size_t best = SIZE_MAX;
        for (const auto& c : corners) {
            size_t hidden = 0;
            for (const auto& p : drawn_) hidden += c.contains(cv::Point(int(p.x), int(p.y)));
            if (hidden < best) best = hidden, box = c;
        }
        cv::rectangle(img_, box, kWhite, cv::FILLED);
        cv::rectangle(img_, box, bgr(180, 180, 180), 1);
        for (size_t i = 0; i < entries.size(); ++i) {
            const auto& e = entries[i];
            const int y = box.y + kPad + 8 + kRow * int(i);
            const cv::Point2d a(box.x + kPad, y), b(box.x + kPad + kSwatch, y);
            if (e.kind == LegendEntry::kFill)
                cv::rectangle(img_, cv::Rect(box.x + kPad, y - 7, kSwatch, 14), e.color,
                              cv::FILLED);
            else if (e.kind == LegendEntry::kDashed)
                dashed(a, b, e.color, 2);
            else
                segment(a, b, e.color, 3);
            cv::putText(img_, e.label, cv::Point(box.x + 2 * kPad + kSwatch, y + 5), kFont,
                        kTickFont, kText, 1, cv::LINE_AA);
        }
    }

    /// PNG-encodes in memory and writes atomically: imwrite would pick the format from the
    /// temporary file's extension.
    void save(const std::string& path) const {
        std::vector<uchar> png;
        if (!cv::imencode(".png", img_, png))
            throw std::runtime_error("cannot encode plot '" + path + "' as PNG");
        try {
            write_file_atomically(path, std::string(png.begin(), png.end()));
        } catch (const std::exception& e) {
            throw std::runtime_error("cannot write plot '" + path + "': " + e.what());
        }
    }

  private:
    static cv::Point fixed(const cv::Point2d& p) {
        return {int(std::lround(p.x * kSub)), int(std::lround(p.y * kSub))};
    }

    void remember(const std::vector<cv::Point2d>& pts) {
        // A subsample is enough to judge where the curves are.
        const size_t stride = std::max<size_t>(1, pts.size() / 2000);
        for (size_t i = 0; i < pts.size(); i += stride) drawn_.push_back(pts[i]);
    }

    void text_centered(const std::string& s, int cx, int baseline, double scale, int thick) {
        const int w = cv::getTextSize(s, kFont, scale, thick, nullptr).width;
        cv::putText(img_, s, cv::Point(cx - w / 2, baseline), kFont, scale, kText, thick,
                    cv::LINE_AA);
    }

    void draw_ticks(bool x_axis) {
        const double lo = x_axis ? x0_ : y0_, hi = x_axis ? x1_ : y1_;
        const int length = x_axis ? area_.width : area_.height;
        const double step = nice_step(hi - lo, std::max(2, length / 110));
        const int decimals = std::max(0, int(-std::floor(std::log10(step) + 1e-9)));
        for (double v = std::ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) {
            char label[32];
            std::snprintf(label, sizeof label, "%.*f", decimals,
                          std::abs(v) < 1e-9 * step ? 0.0 : v);
            const cv::Size ts = cv::getTextSize(label, kFont, kTickFont, 1, nullptr);
            if (x_axis) {
                const double px = to_px(v, y0_).x;
                segment({px, double(area_.y)}, {px, double(area_.y + area_.height)}, kGrid, 1);
                segment({px, double(area_.y + area_.height)},
                        {px, double(area_.y + area_.height + 6)}, kAxis, 1);
                cv::putText(img_, label,
                            cv::Point(int(px) - ts.width / 2, area_.y + area_.height + 24), kFont,
                            kTickFont, kText, 1, cv::LINE_AA);
            } else {
                const double py = to_px(x0_, v).y;
                segment({double(area_.x), py}, {double(area_.x + area_.width), py}, kGrid, 1);
                segment({double(area_.x - 6), py}, {double(area_.x), py}, kAxis, 1);
                cv::putText(img_, label,
                            cv::Point(area_.x - 10 - ts.width, int(py) + ts.height / 2), kFont,
                            kTickFont, kText, 1, cv::LINE_AA);
            }
        }
    }

    /// Hershey text cannot rotate: draw it on a strip, turn the strip, and darken the canvas
    /// with it.
    void draw_vertical_label(const std::string& s) {
        if (s.empty()) return;
        int baseline = 0;
        const cv::Size ts = cv::getTextSize(s, kFont, kLabelFont, 1, &baseline);
        cv::Mat strip(ts.height + baseline + 4, ts.width + 4, CV_8UC3, kWhite);
        cv::putText(strip, s, cv::Point(2, ts.height + 2), kFont, kLabelFont, kText, 1,
                    cv::LINE_AA);
        cv::rotate(strip, strip, cv::ROTATE_90_COUNTERCLOCKWISE);
        const int x = 14, y = area_.y + area_.height / 2 - strip.rows / 2;
        const cv::Rect r =
            cv::Rect(x, y, strip.cols, strip.rows) & cv::Rect(0, 0, img_.cols, img_.rows);
        cv::Mat roi = img_(r);
        cv::min(roi, strip(cv::Rect(0, 0, r.width, r.height)), roi);
    }

    cv::Mat img_;
    cv::Rect area_;
    std::string title_, xlabel_, ylabel_;
    double x0_ = 0, x1_ = 1, y0_ = 0, y1_ = 1;
    std::vector<cv::Point2d> drawn_;
};

std::string format(const char* f, double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, f, v);
    return buf;
}

std::string title_or(const PlotStyle& style, const std::string& fallback) {
    return style.title.empty() ? fallback : style.title + ": " + fallback;
}

/// The Middlebury colour wheel (colorcode.cpp, Baker et al. 2011): 55 colours through
/// red-yellow-green-cyan-blue-magenta, spaced by perceptual distance.
using Wheel = std::array<std::array<int, 3>, 55>;
const Wheel& colour_wheel() {
    static const Wheel wheel = [] {
        Wheel w{};
        constexpr int RY = 15, YG = 6, GC = 4, CB = 11, BM = 13, MR = 6;
        int k = 0;
        for (int i = 0; i < RY; ++i) w[k++] = {255, 255 * i / RY, 0};
        for (int i = 0; i < YG; ++i) w[k++] = {255 - 255 * i / YG, 255, 0};
        for (int i = 0; i < GC; ++i) w[k++] = {0, 255, 255 * i / GC};
        for (int i = 0; i < CB; ++i) w[k++] = {0, 255 - 255 * i / CB, 255};
        for (int i = 0; i < BM; ++i) w[k++] = {255 * i / BM, 0, 255};
        for (int i = 0; i < MR; ++i) w[k++] = {255, 0, 255 - 255 * i / MR};
        return w;
    }();
    return wheel;
}

}  // namespace

StageTimes read_stage_times(const std::string& report_path) {
    std::ifstream in(report_path);
    if (!in) throw std::runtime_error("cannot read report '" + report_path + "'");
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(in);
    } catch (const nlohmann::json::exception& e) {
        throw std::runtime_error("report '" + report_path + "' is not valid JSON: " + e.what());
    }
    if (!j.contains("per_frame") || !j["per_frame"].is_array())
        throw std::runtime_error("report '" + report_path + "' has no per_frame array");
    StageTimes t;
    // Pipeline order first; JSON objects iterate alphabetically.
    for (const char* s : {"decode", "preprocess", "track", "integrate", "raycast"})
        if (j.contains("stages") && j["stages"].contains(s)) t.names.emplace_back(s);
    if (j.contains("stages") && j["stages"].is_object())
        for (const auto& [name, value] : j["stages"].items())
            if (std::find(t.names.begin(), t.names.end(), name) == t.names.end())
                t.names.push_back(name);
    if (t.names.empty() && !j["per_frame"].empty() && j["per_frame"][0].contains("ms"))
        for (const auto& [name, value] : j["per_frame"][0]["ms"].items()) t.names.push_back(name);
    t.ms.assign(t.names.size(), {});
    try {
        for (const auto& f : j["per_frame"]) {
            t.frames.push_back(f.value("index", int(t.frames.size())));
            for (size_t k = 0; k < t.names.size(); ++k) {
                double v = 0;
                if (f.contains("ms") && f["ms"].contains(t.names[k])) v = f["ms"][t.names[k]];
                t.ms[k].push_back(v);
            }
        }
    } catch (const nlohmann::json::exception& e) {
        throw std::runtime_error("report '" + report_path + "': bad per_frame entry: " + e.what());
    }
    return t;
}

void plot_trajectory_topview(const std::string& path, const Trajectory& gt, const Trajectory& est,
                             const AteResult& ate, const PlotStyle& style) {
    if (ate.matches.empty()) throw std::invalid_argument("plot_trajectory_topview: no matches");
    // GT over the matched time span only: a partial sequence has GT far beyond it.
    double t0 = 1e300, t1 = -1e300;
    for (const auto& [g, e] : ate.matches) {
        if (g >= gt.size() || e >= est.size())
            throw std::invalid_argument("plot_trajectory_topview: match index out of range");
        t0 = std::min(t0, gt[g].timestamp), t1 = std::max(t1, gt[g].timestamp);
    }
    std::vector<Eigen::Vector3d> g_pts, e_pts;
    for (const auto& p : gt)
        if (p.timestamp >= t0 && p.timestamp <= t1) g_pts.push_back(p.T_world_camera.translation());
    for (const auto& p : est)
        e_pts.push_back(ate.scale * ate.rotation * p.T_world_camera.translation() +
                        ate.translation);

    // The two axes along which the ground truth spreads most, in x, y, z order.
    Eigen::Vector3d mean = Eigen::Vector3d::Zero(), var = Eigen::Vector3d::Zero();
    for (const auto& p : g_pts) mean += p;
    mean /= double(g_pts.size());
    for (const auto& p : g_pts) var += (p - mean).cwiseAbs2();
    std::array<int, 3> order = {0, 1, 2};
    std::sort(order.begin(), order.end(), [&](int a, int b) { return var[a] > var[b]; });
    const int ax = std::min(order[0], order[1]), ay = std::max(order[0], order[1]);
    const char* names[3] = {"x", "y", "z"};

    double x0 = 1e300, x1 = -1e300, y0 = 1e300, y1 = -1e300;
    for (const auto* set : {&g_pts, &e_pts})
        for (const auto& p : *set) {
            x0 = std::min(x0, p[ax]), x1 = std::max(x1, p[ax]);
            y0 = std::min(y0, p[ay]), y1 = std::max(y1, p[ay]);
        }
    const double pad = 0.06 * std::max({x1 - x0, y1 - y0, 1e-3});
    Figure fig({style.width, style.height,
                title_or(style, "trajectory top view, ATE RMSE " +
                                    format("%.2f cm", 100 * ate.error.rmse) + " over " +
                                    std::to_string(ate.error.count) + " poses")},
               std::string(names[ax]) + " (m)", std::string(names[ay]) + " (m)");
    fig.set_range(x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    fig.equal_aspect();
    fig.draw_axes();
    auto px = [&](const Eigen::Vector3d& p) { return fig.to_px(p[ax], p[ay]); };
    // ATE residuals under the curves.
    for (const auto& [g, e] : ate.matches)
        fig.segment(px(gt[g].T_world_camera.translation()), px(e_pts[e]), kDifference, 1);
    std::vector<cv::Point2d> g_px, e_px;
    for (const auto& p : g_pts) g_px.push_back(px(p));
    for (const auto& p : e_pts) e_px.push_back(px(p));
    const cv::Scalar c_gt = bgr(plot_colors::kGroundTruth), c_est = bgr(plot_colors::kEstimate);
    fig.polyline(g_px, c_gt, 4);  // wider, under the estimate: both stay visible where they agree
    fig.polyline(e_px, c_est, 2);
    if (!g_px.empty()) fig.dot(g_px.front(), 5, c_gt);
    if (!e_px.empty()) fig.dot(e_px.front(), 4, c_est);
    fig.legend({{"ground truth (dot: start)", c_gt},
                {ate.scale != 1.0 ? "estimate (aligned, scaled)" : "estimate (aligned)", c_est},
                {"difference", kDifference}});
    fig.save(path);
}

void plot_ate_over_time(const std::string& path, const Trajectory& est, const AteResult& ate,
                        const PlotStyle& style) {
    if (ate.matches.empty() || ate.errors.size() != ate.matches.size())
        throw std::invalid_argument("plot_ate_over_time: the ATE result has no per-match errors");
    std::vector<std::pair<double, double>> te;  // (time, error cm)
    for (size_t k = 0; k < ate.matches.size(); ++k) {
        if (ate.matches[k].second >= est.size())
            throw std::invalid_argument("plot_ate_over_time: match index out of range");
        te.emplace_back(est[ate.matches[k].second].timestamp, 100 * ate.errors[k]);
    }
    std::sort(te.begin(), te.end());
    const double t_first = te.front().first;
    double e_max = 0;
    for (const auto& [t, e] : te) e_max = std::max(e_max, e);
    double y0 = 0, y1 = std::max(e_max * 1.08, 1e-3);
    nice_range(y0, y1, 6);
    Figure fig({style.width, style.height, title_or(style, "absolute trajectory error over time")},
               "time since first pose (s)", "translational error (cm)");
    fig.set_range(0, te.back().first - t_first, y0, y1);
    fig.draw_axes();
    std::vector<cv::Point2d> pts;
    for (const auto& [t, e] : te) pts.push_back(fig.to_px(t - t_first, e));
    const cv::Scalar c_est = bgr(plot_colors::kEstimate);
    fig.polyline(pts, c_est, 2);
    const double rmse_cm = 100 * ate.error.rmse;
    fig.dashed(fig.to_px(0, rmse_cm), fig.to_px(te.back().first - t_first, rmse_cm), kRmse, 2);
    fig.legend({{"error per pose", c_est},
                {"RMSE " + format("%.2f cm", rmse_cm) + " (max " + format("%.2f cm", e_max) + ")",
                 kRmse, LegendEntry::kDashed}});
    fig.save(path);
}

void plot_stage_times(const std::string& path, const StageTimes& times, const PlotStyle& style) {
    const size_t n = times.frames.size();
    if (times.ms.size() != times.names.size())
        throw std::invalid_argument("plot_stage_times: " + std::to_string(times.names.size()) +
                                    " stage names but " + std::to_string(times.ms.size()) +
                                    " series");
    for (size_t k = 0; k < times.ms.size(); ++k)
        if (times.ms[k].size() != n)
            throw std::invalid_argument("plot_stage_times: stage '" + times.names[k] + "' has " +
                                        std::to_string(times.ms[k].size()) + " values for " +
                                        std::to_string(n) + " frames");
    // Cumulative sums: stage k fills the band between cum[k] and cum[k + 1].
    std::vector<std::vector<double>> cum(times.ms.size() + 1, std::vector<double>(n, 0.0));
    for (size_t k = 0; k < times.ms.size(); ++k)
        for (size_t i = 0; i < n; ++i) cum[k + 1][i] = cum[k][i] + std::max(0.0, times.ms[k][i]);
    double top = 0;
    for (double v : cum.back()) top = std::max(top, v);
    // Headroom for the legend above the bands: 90 % of the frames stay below it, the rare
    // spikes may run behind it.
    std::vector<double> sorted = cum.back();
    std::sort(sorted.begin(), sorted.end());
    const double p90 = sorted.empty() ? 0.0 : sorted[size_t(0.9 * double(sorted.size() - 1))];
    const double legend_fraction =
        double(40 + 24 * times.names.size()) / double(std::max(200, style.height) - 130);
    double y0 = 0, y1 = std::max({1.0, top * 1.05, p90 / std::max(0.2, 1.0 - legend_fraction)});
    nice_range(y0, y1, 6);
    const double f0 = n ? times.frames.front() : 0, f1 = n ? times.frames.back() : 1;
    double mean_total = 0;
    for (double v : cum.back()) mean_total += v;
    mean_total /= std::max<size_t>(1, n);
    Figure fig({style.width, style.height,
                title_or(style, "time per frame by stage, mean " + format("%.1f ms", mean_total) +
                                    " (stacked)")},
               "frame", "milliseconds");
    fig.set_range(f0, f1, y0, y1);
    fig.draw_axes();
    std::vector<LegendEntry> legend;
    for (size_t k = 0; k < times.ms.size(); ++k) {
        const cv::Scalar c = kPalette[k % kPalette.size()];
        if (n >= 2) {
            std::vector<cv::Point2d> band;
            for (size_t i = 0; i < n; ++i)
                band.push_back(fig.to_px(times.frames[i], cum[k + 1][i]));
            for (size_t i = n; i-- > 0;) band.push_back(fig.to_px(times.frames[i], cum[k][i]));
            fig.fill(band, c);
        }
        const double mean =
            n ? std::accumulate(times.ms[k].begin(), times.ms[k].end(), 0.0) / double(n) : 0.0;
        legend.push_back({times.names[k] + format(" (mean %.1f ms)", mean), c, LegendEntry::kFill});
    }
    if (n >= 2) {
        std::vector<cv::Point2d> total;
        for (size_t i = 0; i < n; ++i) total.push_back(fig.to_px(times.frames[i], cum.back()[i]));
        fig.polyline(total, kText, 1);
    }
    // The legend goes top-left or top-right: stacked bands fill the bottom.
    fig.legend(legend);
    fig.save(path);
}

// ---- optical flow ----------------------------------------------------------------------------

Rgb8 flow_color(float u, float v) {
    const Wheel& wheel = colour_wheel();
    const int ncols = int(wheel.size());
    const float rad = std::sqrt(u * u + v * v);
    const float a = std::atan2(-v, -u) / std::numbers::pi_v<float>;
    const float fk = (a + 1.0f) / 2.0f * float(ncols - 1);
    const int k0 = std::clamp(int(fk), 0, ncols - 1);
    const int k1 = (k0 + 1) % ncols;
    const float f = fk - float(k0);
    Rgb8 pix = Rgb8::Zero();
    for (int b = 0; b < 3; ++b) {
        const float col0 = float(wheel[k0][b]) / 255.0f, col1 = float(wheel[k1][b]) / 255.0f;
        float col = (1.0f - f) * col0 + f * col1;
        if (rad <= 1.0f)
            col = 1.0f - rad * (1.0f - col);  // saturation grows with the radius
        else
            col *= 0.75f;  // out of range
        pix[b] = uint8_t(std::clamp(std::lround(255.0f * col), 0L, 255L));
    }
    return pix;
}

ColorImage flow_to_color(const Image<Eigen::Vector2f>& flow, float max_flow) {
    if (!(max_flow > 0.0f)) {
        double largest = 0.0;
        for (const auto& v : flow.data)
            if (v.allFinite()) largest = std::max(largest, v.cast<double>().norm());
        max_flow = float(largest);
    }
    if (!(max_flow > 0.0f)) max_flow = 1.0f;  // all zero (or unknown): white (or black)
    ColorImage out(flow.width, flow.height, Rgb8::Zero());
    const float inv = 1.0f / max_flow;
    tbb::parallel_for(tbb::blocked_range<int>(0, flow.height, 8), [&](const auto& rows) {
        for (int y = rows.begin(); y < rows.end(); ++y)
            for (int x = 0; x < flow.width; ++x) {
                const auto& v = flow(x, y);
                out(x, y) = v.allFinite() ? flow_color(v.x() * inv, v.y() * inv) : Rgb8(0, 0, 0);
            }
    });
    return out;
}

}  // namespace vscan::eval
