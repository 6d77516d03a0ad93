#include "scanner/scanner.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "io/binary.hpp"
#include "scanner/tsdf_map.hpp"

namespace vscan::scanner {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
    return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

constexpr uint32_t kStateMagic = 0x53435653;  // "SVCS"
constexpr uint32_t kStateVersion = 3;         // 2: without the velocity and frame count; 3: the
                                              // previous frame's luma

void write_pose(binary::Writer& w, const Eigen::Isometry3d& T) {
    w.value(Eigen::Matrix<double, 3, 4>(T.matrix().topRows<3>()));
}

Eigen::Isometry3d read_pose(binary::Reader& r, const char* field) {
    const auto m = r.value<Eigen::Matrix<double, 3, 4>>(field);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.matrix().topRows<3>() = m;
    return T;
}

double rotation_deg(const Eigen::Isometry3d& T) {
    return Eigen::AngleAxisd(T.rotation()).angle() * 180.0 / M_PI;
}

}  // namespace

Scanner::Scanner(const Intrinsics& K, const ScanConfig& config) : K_(K), config_(config) {
    // The depth range is one setting, ScanConfig's: each stage's copy is either left at its
    // default or set to the same value, and is then overwritten with it.
    if (!(config_.min_depth > 0.0f && config_.max_depth > config_.min_depth))
        throw std::invalid_argument("ScanConfig: the depth range [" +
                                    std::to_string(config_.min_depth) + ", " +
                                    std::to_string(config_.max_depth) + "] m is empty");
    const auto one_range = [&](float& copy, float default_value, float value, const char* name) {
        if (copy != default_value && copy != value)
            throw std::invalid_argument(std::string("ScanConfig: ") + name + " = " +
                                        std::to_string(copy) +
                                        " differs from the scan's depth range; set "
                                        "ScanConfig::min_depth / max_depth instead");
        copy = value;
    };
    one_range(config_.volume.min_depth, tsdf::VolumeConfig{}.min_depth, config_.min_depth,
              "volume.min_depth");
    one_range(config_.volume.max_depth, tsdf::VolumeConfig{}.max_depth, config_.max_depth,
              "volume.max_depth");
    one_range(config_.preprocess.min_depth, PreprocessConfig{}.min_depth, config_.min_depth,
              "preprocess.min_depth");
    one_range(config_.preprocess.max_depth, PreprocessConfig{}.max_depth, config_.max_depth,
              "preprocess.max_depth");
    one_range(config_.surfels.min_depth, SurfelConfig{}.min_depth, config_.min_depth,
              "surfels.min_depth");
    one_range(config_.surfels.max_depth, SurfelConfig{}.max_depth, config_.max_depth,
              "surfels.max_depth");
    one_range(config_.raycast.min_depth, raycast::RaycastConfig{}.min_depth, config_.min_depth,
              "raycast.min_depth");
    // The photometric term needs the model's colour; geometry-only tracking does not.
    config_.raycast.compute_color = config_.icp.color_weight > 0;
    config_.surfels.predict_level = config_.raycast.level;  // --prediction-level: both backends
    if (config_.map == MapKind::kTsdf)
        map_ = std::make_unique<TsdfMap>(config_.volume, config_.raycast);
    else
        map_ = std::make_unique<SurfelMap>(config_.surfels, config_.volume);
}

const tsdf::Volume& Scanner::volume() const {
    const auto* tsdf = dynamic_cast<const TsdfMap*>(map_.get());
    if (!tsdf)
        throw std::logic_error(std::string("Scanner::volume(): the map backend is ") +
                               map_kind_name(map_->kind()) + ", not tsdf");
    return tsdf->volume();
}

std::string Scanner::reject_reason(const icp::Result& r, const Eigen::Isometry3d& T_prev,
                                   double motion_scale) const {
    const auto& g = config_.gates;
    char buf[128];
    if (r.inlier_ratio < g.min_inlier_ratio) {
        std::snprintf(buf, sizeof buf, "inlier ratio %.2f < %.2f", r.inlier_ratio,
                      g.min_inlier_ratio);
        return buf;
    }
    const double max_rmse =
        r.inlier_ratio >= g.wide_overlap_ratio ? g.max_rmse_wide_overlap : g.max_rmse;
    if (r.rmse > max_rmse) {
        std::snprintf(buf, sizeof buf, "rmse %.4f m > %.4f m at inlier ratio %.2f", r.rmse,
                      max_rmse, r.inlier_ratio);
        return buf;
    }
    if (r.min_eigenvalue < g.min_eigenvalue) {
        std::snprintf(buf, sizeof buf, "degenerate geometry (min eigenvalue %.2g)",
                      r.min_eigenvalue);
        return buf;
    }
    const Eigen::Isometry3d motion = T_prev.inverse() * r.transform;
    if (motion.translation().norm() > g.max_translation * motion_scale ||
        rotation_deg(motion) > g.max_rotation_deg * motion_scale) {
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
    // The frame's luma pyramid, when a photometric term will read it (now, or as the previous
    // frame of the next one).
    const bool has_color = !frame.color.empty();
    if (has_color && (config_.icp.color_weight > 0 || config_.icp.frame_color_weight > 0))
        intensity_pyramid(frame.color, pyramid_);
    const FramePyramid& pyramid = pyramid_;
    out.ms[kPreprocess] = ms_since(t0);

    Eigen::Isometry3d T = T_last_;
    if (!has_prediction_) {
        out.tracked = true;  // the first frame defines the world frame
    } else {
        t0 = Clock::now();
        // Combined 2D/3D tracking when asked: the frame's luma against the prediction's colour
        // and against the previous frame's luma.
        const bool model_term = config_.icp.color_weight > 0 && has_color &&
                                prediction_.color.width == prediction_.vertices.width;
        const bool frame_term = config_.icp.frame_color_weight > 0 &&
                                config_.icp.color_weight > 0 && has_color &&
                                previous_intensity_.width == prediction_.vertices.width &&
                                previous_intensity_.height == prediction_.vertices.height;
        const bool photometric = model_term || frame_term;
        if (model_term) masked_intensity(prediction_.color, prediction_.vertices, model_intensity_);
        std::vector<icp::SourceLevel> levels;
        for (const auto& l : pyramid.levels)
            levels.push_back({&l.vertices, &l.normals, photometric ? &l.intensity : nullptr});
        const icp::ProjectiveModel model{&prediction_.vertices,
                                         &prediction_.normals,
                                         prediction_.K,
                                         prediction_.T_world_camera,
                                         model_term ? &model_intensity_ : nullptr,
                                         frame_term ? &previous_intensity_ : nullptr};
        // A rolling shutter's readout as a share of the time since the last tracked frame.
        icp::RollingShutter rolling{0.0, T_last_};
        if (config_.rolling_shutter_ms > 0 && frame.timestamp > t_last_)
            rolling.readout = std::min(
                1.0, 1e-3 * double(config_.rolling_shutter_ms) / (frame.timestamp - t_last_));
        out.icp = icp::align_projective(levels, model, T_last_, config_.icp, rolling);
        // Motion gates scale with the time since the last tracked frame (lost frames, gaps).
        const double motion_scale = std::max(1.0, (frame.timestamp - t_last_) * config_.gates.fps);
        out.lost_reason = reject_reason(out.icp, T_last_, motion_scale);
        if (!out.lost_reason.empty() && config_.recovery.enabled) {
            // Recovery: a wide search at the coarse levels from the last good pose, then the
            // normal ICP from there. Accepted only when it passes the same gates.
            icp::ProjectiveIcpConfig wide = config_.icp;
            wide.max_distance = config_.recovery.max_distance;
            wide.max_normal_angle_deg = config_.recovery.max_normal_angle_deg;
            wide.iterations = config_.recovery.iterations;
            const icp::Result coarse = icp::align_projective(levels, model, T_last_, wide, rolling);
            const icp::Result retry =
                icp::align_projective(levels, model, coarse.transform, config_.icp, rolling);
            if (reject_reason(retry, T_last_, motion_scale).empty()) {
                out.icp = retry;
                out.lost_reason.clear();
                out.recovered = true;
            }
        }
        out.ms[kTrack] = ms_since(t0);
        out.tracked = out.lost_reason.empty();
        if (out.tracked) T = out.icp.transform;
    }
    out.T_world_camera = T;

    if (out.tracked) {
        t0 = Clock::now();
        map_->integrate(frame, pyramid, K_, T);
        out.ms[kIntegrate] = ms_since(t0);

        t0 = Clock::now();
        map_->predict(K_, T, prediction_);  // in place, reusing the images
        has_prediction_ = true;
        out.ms[kRaycast] = ms_since(t0);
        // This frame's luma at the prediction's resolution, for the next frame's
        // frame-to-frame photometric term.
        // (Copied into the same buffer from frame to frame.)
        const Image<float>* luma = nullptr;
        if (has_color && config_.icp.frame_color_weight > 0)
            for (const auto& l : pyramid.levels)
                if (l.intensity.width == prediction_.vertices.width &&
                    l.intensity.height == prediction_.vertices.height) {
                    luma = &l.intensity;
                    break;
                }
        if (luma) {
            previous_intensity_ = *luma;
        } else {
            previous_intensity_ = Image<float>();
        }

        T_last_ = T;
        t_last_ = frame.timestamp;
        trajectory_.push_back({frame.timestamp, T});
    }
    return out;
}

void Scanner::save_state(std::ostream& os) const {
    binary::Writer w(os);
    w.value(kStateMagic);
    w.value(kStateVersion);
    w.value(uint8_t(map_->kind() == MapKind::kTsdf ? 0 : 1));
    w.value(uint8_t(has_prediction_));
    write_pose(w, T_last_);
    w.value(t_last_);
    w.value(uint64_t(trajectory_.size()));
    for (const StampedPose& p : trajectory_) {
        w.value(p.timestamp);
        write_pose(w, p.T_world_camera);
    }
    // The prediction: the next frame is tracked against it, and the TSDF raycast starts every
    // pixel from its previous depth, so a re-raycast would not continue bit for bit.
    w.value(prediction_.K);
    write_pose(w, prediction_.T_world_camera);
    w.image(prediction_.vertices);
    w.image(prediction_.normals);
    w.image(prediction_.color);
    w.image(prediction_.depth);
    w.image(previous_intensity_);
    // The map's state as one sized block: its reader (OpenVDB's stream) may read ahead.
    std::ostringstream map_state(std::ios::binary);
    map_->save_state(map_state);
    w.string(std::move(map_state).str());
    w.check("the scanner state");
}

void Scanner::load_state(std::istream& is) {
    binary::Reader r(is, "scanner state");
    if (r.value<uint32_t>("magic") != kStateMagic) r.fail("not a scanner state");
    if (r.value<uint32_t>("version") != kStateVersion) r.fail("unsupported version");
    const auto kind = r.value<uint8_t>("map backend");
    if (kind != (map_->kind() == MapKind::kTsdf ? 0 : 1))
        throw std::runtime_error(std::string("scanner state is of the ") +
                                 (kind == 0 ? "tsdf" : "surfels") + " backend, this scan uses " +
                                 map_kind_name(map_->kind()));
    has_prediction_ = r.value<uint8_t>("has_prediction") != 0;
    T_last_ = read_pose(r, "last pose");
    r.value(t_last_, "last time");
    const auto n = r.value<uint64_t>("trajectory size");
    if (n > (uint64_t(1) << 32)) r.fail("trajectory size");
    trajectory_.clear();
    trajectory_.reserve(size_t(n));
    for (uint64_t i = 0; i < n; ++i) {
        StampedPose p;
        r.value(p.timestamp, "trajectory");
        p.T_world_camera = read_pose(r, "trajectory");
        trajectory_.push_back(p);
    }
    r.value(prediction_.K, "prediction intrinsics");
    prediction_.T_world_camera = read_pose(r, "prediction pose");
    r.image(prediction_.vertices, "prediction vertices");
    r.image(prediction_.normals, "prediction normals");
    r.image(prediction_.color, "prediction colour");
    r.image(prediction_.depth, "prediction depth");
    r.image(previous_intensity_, "previous frame's intensity");
    std::string map_state;
    r.string(map_state, "map state");
    std::istringstream map_stream(std::move(map_state), std::ios::binary);
    map_->load_state(map_stream);
}

}  // namespace vscan::scanner
