#include "trackers/hand/tracker.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>

#include "icp/camera_terms.hpp"
#include "icp/point_cloud.hpp"
#include "icp/terms.hpp"

namespace vscan::hand {

// ---------------------------------------------------------------------------------------------
struct HandTracker::FrameData {
    icp::PointCloud points;
    Image<uint8_t> mask;
    Image<float> distance;  // to the mask, pixels (0 inside)
    icp::PinholeView view;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    double pixel = 0.002;  // metres per pixel at the hand's depth
};

HandTracker::HandTracker(HandGeometry geometry, const HandTrackerConfig& config, PosePrior prior)
    : base_geometry_(std::move(geometry)),
      config_(config),
      prior_(std::move(prior)),
      model_(base_geometry_, config.sample_spacing) {}

void HandTracker::set_scale(double s) {
    if (!(s > 0)) throw std::invalid_argument("hand scale must be positive");
    const HandPose pose = model_.pose();
    model_ = HandModel(base_geometry_.scaled(s), config_.sample_spacing);
    model_.set_pose(pose);
    scale_ = s;
}

HandTracker::FrameData HandTracker::prepare(const DepthImage& depth, const Intrinsics& K,
                                            const Image<uint8_t>* mask) const {
    FrameData f;
    f.mask = trackers::segment_nearest_blob(depth, mask, config_.segment);
    if (f.mask.empty()) return f;
    std::vector<int> pixels;
    for (int i = 0; i < int(f.mask.size()); ++i)
        if (f.mask.data[size_t(i)]) pixels.push_back(i);
    const size_t max_points = size_t(std::max(config_.max_points, 1));
    const size_t stride = std::max<size_t>(1, (pixels.size() + max_points - 1) / max_points);
    for (size_t k = 0; k < pixels.size(); k += stride) {
        const int u = pixels[k] % depth.width, v = pixels[k] / depth.width;
        f.points.points.push_back(K.backproject(float(u), float(v), depth(u, v)));
    }
    for (const auto& p : f.points.points) f.centroid += p.cast<double>();
    f.centroid /= double(f.points.size());
    f.pixel = f.centroid.z() / K.fx;
    cv::Mat outside(depth.height, depth.width, CV_8U);
    for (int v = 0; v < depth.height; ++v)
        for (int u = 0; u < depth.width; ++u) outside.at<uint8_t>(v, u) = f.mask(u, v) ? 0 : 255;
    cv::Mat dist;
    cv::distanceTransform(outside, dist, cv::DIST_L2, 3);
    f.distance = Image<float>(depth.width, depth.height);
    for (int v = 0; v < depth.height; ++v)
        for (int u = 0; u < depth.width; ++u) f.distance(u, v) = dist.at<float>(v, u);
    f.view.fx = K.fx;
    f.view.fy = K.fy;
    f.view.cx = K.cx;
    f.view.cy = K.cy;
    return f;
}

HandFrameResult HandTracker::solve(const FrameData& data, const HandPose& start, bool use_temporal,
                                   int iterations_scale) {
    const auto t0 = std::chrono::steady_clock::now();
    model_.set_pose(start);
    const double n = double(data.points.size());
    // Weights: the data term is a mean squared distance (m^2); the others are scaled so that a
    // unit of theirs costs as much as a stated distance does there.
    icp::DataTermConfig dc;
    dc.plane_weight = 1.0;
    dc.point_weight = config_.point_weight;
    dc.kernel = icp::RobustKernel{icp::KernelType::Huber, float(config_.kernel_scale)};
    dc.max_distance = float(config_.max_distance);
    icp::TargetToModelTerm data_term(data.points, dc, 1.0 / n);
    // One pixel of silhouette mismatch per sample weighs as half a pixel's width of distance.
    icp::SilhouetteTerm silhouette(
        data.view, data.distance,
        config_.silhouette_weight * 0.25 * data.pixel * data.pixel / double(model_.size()));
    const std::vector<int> angles = [] {
        std::vector<int> a;
        for (int i = 0; i < kAngles; ++i) a.push_back(6 + i);
        return a;
    }();
    // Mahalanobis^2 of 1 costs as (0.2 mm)^2; a radian of frame-to-frame change as 2 mm.
    icp::GaussianPrior pose_prior(angles, prior_.mean, prior_.sqrt_information,
                                  config_.pose_prior_weight * 4e-8, "pose_prior");
    icp::GaussianPrior temporal(angles, previous_.angles,
                                Eigen::MatrixXd::Identity(kAngles, kAngles),
                                use_temporal ? config_.temporal_weight * 4e-6 : 0.0, "temporal");
    CollisionTerm collision(config_.collision_weight * 1.0);
    icp::DampingTerm damping(config_.damping * 1e-8);
    std::vector<icp::Term*> terms = {&data_term, &silhouette, &pose_prior, &collision, &damping};
    if (use_temporal) terms.push_back(&temporal);

    icp::SolverConfig sc;
    sc.solver = icp::SolverType::LevenbergMarquardt;
    sc.tolerance = 1e-4;
    sc.min_residuals = 6;
    HandFrameResult r;
    model_.set_fingers_frozen(true);
    sc.max_iterations = config_.rigid_iterations;
    r.iterations += icp::minimise(model_, terms, sc).iterations;
    model_.set_fingers_frozen(false);
    sc.max_iterations = config_.full_iterations * iterations_scale;
    r.iterations += icp::minimise(model_, terms, sc).iterations;

    r.pose = model_.pose();
    r.hand_found = true;
    r.points = data.points.size();
    double sum = 0;
    for (const auto& p : data.points.points) sum += std::fabs(model_.distance(p.cast<double>()));
    r.e3d_mm = 1e3 * sum / n;
    double outside = 0;
    for (size_t i = 0; i < model_.size(); ++i) {
        Eigen::Vector2d uv;
        if (!data.view.project(model_.point(i), uv)) continue;
        const int u = int(std::lround(uv.x())), v = int(std::lround(uv.y()));
        outside += data.distance.inside(u, v)
                       ? double(data.distance(u, v))
                       : double(std::max(data.distance.width, data.distance.height));
    }
    r.e2d_px = outside / double(std::max<size_t>(model_.size(), 1));
    r.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

std::vector<HandPose> HandTracker::canonical_poses(const FrameData& data) const {
    // Principal axes of the points: the longest along the fingers (hand y), the shortest
    // across the palm (hand z); each sign and a few rolls about the long axis are tried.
    Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
    for (const auto& p : data.points.points) {
        const Eigen::Vector3d d = p.cast<double>() - data.centroid;
        C += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    const Eigen::Vector3d e_long = es.eigenvectors().col(2), e_short = es.eigenvectors().col(0);
    // The model's own centre (rest pose, hand frame), to place on the points' centroid.
    Eigen::Vector3d centre = Eigen::Vector3d::Zero();
    {
        HandModel rest(base_geometry_.scaled(scale_), 0.02);
        for (size_t i = 0; i < rest.size(); ++i) centre += rest.point(i);
        centre /= double(std::max<size_t>(rest.size(), 1));
    }
    std::vector<HandPose> poses;
    const int rolls = std::max(config_.reinit_rolls, 1);
    for (int sy : {1, -1})
        for (int sz : {1, -1})
            for (int k = 0; k < rolls; ++k) {
                const double roll = rolls == 1 ? 0.0 : -0.5 + 1.0 * double(k) / double(rolls - 1);
                const Eigen::Vector3d y = double(sy) * e_long;
                const Eigen::Vector3d z0 = double(sz) * e_short;
                Eigen::Matrix3d R;
                R.col(1) = y;
                R.col(2) = z0;
                R.col(0) = y.cross(z0);
                R = Eigen::AngleAxisd(roll, y).matrix() * R;
                HandPose p;
                p.R = R;
                p.angles = prior_.mean;
                // The points are the near surface: the centre lies a centimetre behind them.
                const Eigen::Vector3d behind = data.centroid + 0.01 * data.centroid.normalized();
                p.t = behind - R * centre;
                poses.push_back(p);
                // And the open hand: flexion is ambiguous from one view (a finger bent at its
                // first joint or at its second can cover the same pixels), so both ends are tried.
                p.angles.setZero();
                poses.push_back(p);
            }
    return poses;
}

namespace {
double fit_score(const HandFrameResult& r) { return r.e3d_mm + 0.5 * r.e2d_px; }
}  // namespace

HandFrameResult HandTracker::fit(const DepthImage& depth, const Intrinsics& K,
                                 const Image<uint8_t>* mask, const HandPose& start,
                                 bool use_temporal) {
    const FrameData data = prepare(depth, K, mask);
    if (data.points.size() < size_t(config_.segment.min_pixels / 4 + 1)) {
        HandFrameResult r;
        r.pose = start;
        return r;
    }
    return solve(data, start, use_temporal);
}

std::pair<double, double> HandTracker::failure_thresholds() const {
    auto median = [](std::vector<double> v) {
        if (v.empty()) return 0.0;
        std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
        return v[v.size() / 2];
    };
    return {std::max(config_.fail_e3d_mm, config_.fail_ratio * median(recent_e3d_)),
            std::max(config_.fail_e2d_px, config_.fail_ratio * median(recent_e2d_))};
}

HandFrameResult HandTracker::fit_search(const DepthImage& depth, const Intrinsics& K,
                                        const Image<uint8_t>* mask, const HandPose* start) {
    const FrameData data = prepare(depth, K, mask);
    HandFrameResult best;
    if (data.points.size() < size_t(config_.segment.min_pixels / 4 + 1)) {
        if (start) best.pose = *start;
        return best;
    }
    if (start) best = solve(data, *start, false);
    for (const HandPose& p : canonical_poses(data)) {
        HandFrameResult c = solve(data, p, false, 3);
        if (!best.hand_found || fit_score(c) < fit_score(best)) best = c;
    }
    return best;
}

HandFrameResult HandTracker::track(const DepthImage& depth, const Intrinsics& K,
                                   const Image<uint8_t>* mask) {
    const auto t0 = std::chrono::steady_clock::now();
    const FrameData data = prepare(depth, K, mask);
    HandFrameResult r;
    if (data.points.size() < size_t(config_.segment.min_pixels / 4 + 1)) {
        r.pose = previous_;
        have_previous_ = false;  // the hand left: re-initialise when it comes back
        return r;
    }
    bool search = !have_previous_;
    if (have_previous_) {
        r = solve(data, previous_, true);
        const auto [e3d_limit, e2d_limit] = failure_thresholds();
        if (r.e3d_mm > e3d_limit || r.e2d_px > e2d_limit) {
            search = true;
            r.reinitialised = true;
            ++reinitialisations_;
        }
    }
    if (search) {
        const bool failed = r.reinitialised;
        for (const HandPose& start : canonical_poses(data)) {
            HandFrameResult c = solve(data, start, false, 3);
            if (!r.hand_found || fit_score(c) < fit_score(r)) r = c;
        }
        r.reinitialised = failed;
    }
    previous_ = r.pose;
    have_previous_ = true;
    auto remember = [](std::vector<double>& v, double x) {
        v.push_back(x);
        if (v.size() > 30) v.erase(v.begin());
    };
    remember(recent_e3d_, r.e3d_mm);
    remember(recent_e2d_, r.e2d_px);
    r.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

double calibrate_scale(HandTracker& tracker, const std::vector<const DepthImage*>& depths,
                       const std::vector<const Image<uint8_t>*>& masks,
                       std::vector<HandPose>& poses, const Intrinsics& K, double lo, double hi) {
    if (depths.empty() || depths.size() != poses.size() || masks.size() != depths.size())
        throw std::invalid_argument("calibrate_scale: one depth, mask slot and pose per frame");
    // A coarse grid, each scale searched from canonical poses on the first frame and carried
    // on frame to frame (a wrong start at a wrong scale must not hold the search), then
    // golden-section refinement around the best from those fits.
    std::vector<HandPose> fitted(poses.size());
    auto cost = [&](double s, bool search, std::vector<HandPose>& out) {
        tracker.set_scale(s);
        double sum = 0;
        for (size_t i = 0; i < depths.size(); ++i) {
            HandFrameResult r;
            if (!search) {
                r = tracker.fit(*depths[i], K, masks[i], out[i], false);
            } else if (i == 0) {
                r = tracker.fit_search(*depths[i], K, masks[i], &poses[i]);
            } else {
                // From its own pose, or on from the previous frame's fit (which the search of
                // the first frame may have corrected).
                r = tracker.fit(*depths[i], K, masks[i], poses[i], false);
                const HandFrameResult c = tracker.fit(*depths[i], K, masks[i], out[i - 1], false);
                if (fit_score(c) < fit_score(r)) r = c;
            }
            sum += fit_score(r);
            out[i] = r.pose;
        }
        return sum / double(depths.size());
    };
    constexpr int kGrid = 5;
    double best_s = lo, best_f = std::numeric_limits<double>::infinity();
    for (int k = 0; k < kGrid; ++k) {
        const double s = lo + (hi - lo) * k / (kGrid - 1);
        std::vector<HandPose> out(poses.size());
        const double f = cost(s, true, out);
        if (f < best_f) best_f = f, best_s = s, fitted = out;
    }
    const double step = (hi - lo) / (kGrid - 1);
    const double g = (std::sqrt(5.0) - 1) / 2;
    double a = std::max(lo, best_s - step), b = std::min(hi, best_s + step);
    std::vector<HandPose> p1 = fitted, p2 = fitted;
    double x1 = b - g * (b - a), x2 = a + g * (b - a);
    double f1 = cost(x1, false, p1), f2 = cost(x2, false, p2);
    while (b - a > 0.01) {
        if (f1 < f2) {
            b = x2, x2 = x1, f2 = f1, p2 = p1, x1 = b - g * (b - a), p1 = fitted;
            f1 = cost(x1, false, p1);
        } else {
            a = x1, x1 = x2, f1 = f2, p1 = p2, x2 = a + g * (b - a), p2 = fitted;
            f2 = cost(x2, false, p2);
        }
    }
    double best = best_s;
    std::vector<HandPose> best_poses = fitted;
    if (std::min(f1, f2) < best_f) {
        best = f1 < f2 ? x1 : x2;
        best_poses = f1 < f2 ? p1 : p2;
    }
    tracker.set_scale(best);
    poses = best_poses;
    return best;
}

}  // namespace vscan::hand
