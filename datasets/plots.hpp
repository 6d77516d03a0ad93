#pragma once
/// @brief Evaluation plots as PNG (drawn with OpenCV): trajectory top view of the ground truth
/// against the aligned estimate, ATE over time, and milliseconds per stage over the frames.
/// Every plot is written atomically (temporary file + rename), so a failed run leaves no
/// partial image; errors throw std::runtime_error naming the path. And the picture of an
/// optical-flow field, the Middlebury colour coding.
#include <string>
#include <vector>

#include <Eigen/Core>

#include "datasets/evaluate.hpp"
#include "io/image.hpp"
#include "io/trajectory.hpp"

namespace vscan::eval {

/// Canvas size and title of a plot; the title is drawn above the axes.
struct PlotStyle {
    int width = 1000;
    int height = 700;
    std::string title;
};

/// Per-frame stage timings, as `report.json`'s `per_frame[].ms` holds them.
struct StageTimes {
    std::vector<int> frames;              ///< frame index of each row
    std::vector<std::string> names;       ///< stage names, in drawing order
    std::vector<std::vector<double>> ms;  ///< ms[stage][row]
};

/// Reads the per-frame stage timings of a `vscan scan` report.json (stages in the order of its
/// `stages` object). Throws std::runtime_error naming the file on a missing file, bad JSON or
/// a report without `per_frame`.
[[nodiscard]] StageTimes read_stage_times(const std::string& report_path);

/// Top view of the ground truth and of the estimate aligned with `ate` (p ↦ s R p + t), on
/// the two world axes along which the ground truth spreads most, equal scale on both; thin
/// lines join each matched pair (the ATE residuals). GT is drawn over the time span of the
/// matches only.
void plot_trajectory_topview(const std::string& path, const Trajectory& gt, const Trajectory& est,
                             const AteResult& ate, const PlotStyle& style = {});

/// Per-match translational error (cm) against the estimate's timestamp (seconds from its
/// first match), with the RMSE as a dashed line.
void plot_ate_over_time(const std::string& path, const Trajectory& est, const AteResult& ate,
                        const PlotStyle& style = {});

/// Milliseconds per frame, stacked by stage (the top edge is the frame's total).
/// Throws std::invalid_argument when the rows of `times` disagree in length.
void plot_stage_times(const std::string& path, const StageTimes& times,
                      const PlotStyle& style = {});

/// @brief Middlebury colour coding of an optical-flow field (Baker et al. 2011, colorcode.cpp;
/// the flow of icp/flow.hpp, NaN where unknown): hue from the direction on a 55-colour
/// wheel, saturation from |d| / max_flow; zero flow is white, unknown black, and vectors longer
/// than max_flow are darkened (x 0.75). max_flow <= 0: the largest valid magnitude. Channels are
/// rounded where colorcode.cpp truncates (at most 1 apart).
[[nodiscard]] ColorImage flow_to_color(const Image<Eigen::Vector2f>& flow, float max_flow = 0.0f);
/// @brief The colour of one normalised flow vector (|(u, v)| = 1 is the rim of the wheel).
[[nodiscard]] Rgb8 flow_color(float u, float v);

/// The colours the plots use, RGB (for tests and documentation).
namespace plot_colors {
inline constexpr unsigned char kGroundTruth[3] = {31, 119, 180};  // blue
inline constexpr unsigned char kEstimate[3] = {255, 127, 14};     // orange
}  // namespace plot_colors

}  // namespace vscan::eval
