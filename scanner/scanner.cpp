#include "scanner/scanner.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>

namespace vscan::scanner {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

double rotation_deg(const Eigen::Isometry3d& T) {
    return Eigen::AngleAxisd(T.rotation()).angle() * 180.0 / M_PI;
}

}  // namespace

Scanner::Scanner(const Intrinsics& K, const ScanConfig& config)
    : K_(K), config_(config), volume_(config.volume) {
    // The preprocessing range and the integration range are one setting: the volume's.
    config_.preprocess.min_depth = config_.volume.min_depth;
    config_.preprocess.max_depth = config_.volume.max_depth;
    config_.raycast.min_depth = config_.volume.min_depth;
}

std::string Scanner::reject_reason(const icp::Result& r, const Eigen::Isometry3d& T_prev) const {
    const auto& g = config_.gates;
    char buf[128];
    if (r.inlier_ratio < g.min_inlier_ratio) {
        std::snprintf(buf, sizeof buf, "inlier ratio %.2f < %.2f", r.inlier_ratio,
                      g.min_inlier_ratio);
        return buf;
    }
    if (r.rmse > g.max_rmse) {
        std::snprintf(buf, sizeof buf, "rmse %.4f m > %.4f m", r.rmse, g.max_rmse);
        return buf;
    }
    if (r.min_eigenvalue < g.min_eigenvalue) {
        std::snprintf(buf, sizeof buf, "degenerate geometry (min eigenvalue %.2g)",
                      r.min_eigenvalue);
        return buf;
    }
    const Eigen::Isometry3d motion = T_prev.inverse() * r.transform;
    if (motion.translation().norm() > g.max_translation ||
        rotation_deg(motion) > g.max_rotation_deg) {
        std::snprintf(buf, sizeof buf, "implausible motion (%.3f m, %.1f deg)",
                      motion.translation().norm(), rotation_deg(motion));
        return buf;
    }
    return {};
}

FrameResult Scanner::process(const Frame& frame) {
    FrameResult out;
    out.index = frame.index;
    out.timestamp = frame.timestamp;

    auto t0 = Clock::now();
    // In place: the pyramid's images are reused from frame to frame (fresh multi-MB images
    // cost tens of ms in page faults here).
    preprocess(frame.depth, K_, config_.preprocess, pyramid_);
    const FramePyramid& pyramid = pyramid_;
    out.ms[kPreprocess] = ms_since(t0);

    Eigen::Isometry3d T = T_last_;
    if (!prediction_) {
        out.tracked = true;  // the first frame defines the world frame
    } else {
        t0 = Clock::now();
        std::vector<icp::SourceLevel> levels;
        for (const auto& l : pyramid.levels) levels.push_back({&l.vertices, &l.normals});
        const icp::ProjectiveModel model{&prediction_->vertices, &prediction_->normals,
                                         prediction_->K, prediction_->T_world_camera};
        const Eigen::Isometry3d T_init = config_.constant_velocity ? T_last_ * velocity_ : T_last_;
        out.icp = icp::align_projective(levels, model, T_init, config_.icp);
        out.ms[kTrack] = ms_since(t0);
        out.lost_reason = reject_reason(out.icp, T_last_);
        out.tracked = out.lost_reason.empty();
        if (out.tracked) T = out.icp.transform;
    }
    out.T_world_camera = T;

    if (out.tracked) {
        t0 = Clock::now();
        volume_.integrate(frame.depth, frame.color, K_, T);
        out.ms[kIntegrate] = ms_since(t0);

        t0 = Clock::now();
        // In place: each pixel starts its ray from its own previous depth, and the images
        // are reused rather than allocated every frame.
        if (prediction_) {
            raycast::raycast_into(volume_, K_, T, config_.raycast, &*prediction_, *prediction_);
        } else {
            prediction_ = raycast::raycast(volume_, K_, T, config_.raycast);
        }
        out.ms[kRaycast] = ms_since(t0);

        if (frames_seen_ > 0) velocity_ = T_last_.inverse() * T;
        T_last_ = T;
        trajectory_.push_back({frame.timestamp, T});
    } else {
        // A lost frame is neither fused nor trusted as a motion estimate: the next frame is
        // tracked against the same prediction, from the last good pose with no velocity.
        velocity_ = Eigen::Isometry3d::Identity();
    }
    ++frames_seen_;
    return out;
}

}  // namespace vscan::scanner
