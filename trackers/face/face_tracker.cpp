#include "trackers/face/face_tracker.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>
#include <stdexcept>
#include <string>

#include "icp/camera_terms.hpp"
#include "icp/correspondence.hpp"
#include "icp/solver.hpp"
#include "icp/terms.hpp"
#include "trackers/face/photometric.hpp"

namespace vscan::face {
namespace {

/// The model +z towards the camera and y up: a half turn about x.
Eigen::Matrix3d facing_camera() {
    return Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).matrix();
}

double median(std::vector<double> v) {
    if (v.empty()) return 0;
    std::nth_element(v.begin(), v.begin() + long(v.size() / 2), v.end());
    return v[v.size() / 2];
}

/// The face-area vertices (all where the rig names none), evenly thinned to `max_points` (the
/// vertex order of a mesh is spatially coherent): the depth data term's model points.
std::vector<int> thinned_face(const BlendshapeRig& rig, int max_points) {
    std::vector<int> face = rig.face_vertices;
    if (face.empty()) {
        face.resize(rig.neutral.size());
        std::iota(face.begin(), face.end(), 0);
    }
    const size_t stride = std::max<size_t>(
        1, (face.size() + size_t(max_points) - 1) / size_t(std::max(max_points, 1)));
    std::vector<int> out;
    for (size_t k = 0; k < face.size(); k += stride) out.push_back(face[k]);
    return out;
}

}  // namespace

FaceTracker::FaceTracker(const BlendshapeRig& rig, const FaceTrackerConfig& config)
    : rig_(&rig), config_(config), model_(rig, [&] {
          std::vector<int> out = thinned_face(rig, config.max_points);
          // The landmark vertices follow as model points of their own (the depth term keeps
          // to the thinned face before them).
          for (int l : rig.landmark_vertices)
              if (std::find(out.begin(), out.end(), l) == out.end()) out.push_back(l);
          return out;
      }()) {
    rig.validate();
    const auto& v = model_.vertices();
    data_points_ = thinned_face(rig, config.max_points).size();
    for (int l : rig.landmark_vertices)
        landmark_points_.push_back(size_t(std::find(v.begin(), v.end(), l) - v.begin()));
    std::vector<int> rigid = rig.rigid_vertices;
    std::sort(rigid.begin(), rigid.end());
    for (size_t i = 0; i < data_points_; ++i)
        if (rigid.empty() || std::binary_search(rigid.begin(), rigid.end(), v[i]))
            rigid_points_.push_back(i);
    if (rigid_points_.size() < 20) {
        rigid_points_.clear();
        for (size_t i = 0; i < data_points_; ++i) rigid_points_.push_back(i);
    }
    previous_.weights = Eigen::VectorXd::Zero(rig.expressions());
    previous_.identity = Eigen::VectorXd::Zero(rig.identities());
    texture_.assign(data_points_, 0.0);
    texture_count_.assign(data_points_, 0);
}

void FaceTracker::set_calibrating(bool on) {
    if (calibrating_ && !on && !identity_samples_.empty()) {
        Eigen::VectorXd mean = Eigen::VectorXd::Zero(rig_->identities());
        double scale = 0;
        const size_t first = std::min(identity_samples_.size() - 1,
                                      size_t(std::clamp(config_.calibration_skip, 0.0, 1.0) *
                                             double(identity_samples_.size())));
        for (size_t k = first; k < identity_samples_.size(); ++k)
            mean += identity_samples_[k].identity, scale += identity_samples_[k].scale;
        previous_.identity = mean / double(identity_samples_.size() - first);
        previous_.scale = scale / double(identity_samples_.size() - first);
        identity_samples_.clear();
        // The texture starts afresh on the held identity.
        std::fill(texture_count_.begin(), texture_count_.end(), 0);
    }
    calibrating_ = on;
}

FaceFrameResult FaceTracker::solve(const PointMap& points, const PointMap& normals,
                                   const Intrinsics& K, const FaceState& start, bool temporal,
                                   int iterations_scale, const Landmarks2D* landmarks,
                                   const Photometric& photometric) {
    FaceFrameResult r;
    model_.set(start);
    // 2D landmarks: one observation per landmark seen, each weighted as maximum likelihood
    // would weight it against the depth term (a mean over its N matches, 1/N each):
    // (sigma_depth / sigma_landmark)^2 / N (N of the stage's depth term), with sigma_depth =
    // 1.5 mm (the sensor at 0.65 m) and sigma_landmark = 1.5 px (synth-face's default), times
    // landmark_weight. Measured on the built-in face (seed 1, 1.5 px noise; docs/FACE.md has
    // the runs): weight RMSE 0.101 without landmarks, 0.088 at 0.3x, 0.083 at 0.7x, 0.084 at
    // 1x, 0.085 at 1.4x, 0.091 at 2x, 0.112 at 5x; the Huber scale within 2 % from 1 to 3 px.
    icp::PinholeView view;
    view.fx = K.fx, view.fy = K.fy, view.cx = K.cx, view.cy = K.cy;
    std::vector<icp::ProjectedLandmarkTerm::Observation> seen, seen_rigid;
    if (landmarks && config_.landmark_weight > 0) {
        std::vector<char> rigid(landmark_points_.size(), 0);
        for (int l : rig_->rigid_landmarks) rigid[size_t(l)] = 1;
        for (size_t k = 0; k < landmarks->size(); ++k)
            if ((*landmarks)[k].allFinite()) {
                seen.push_back({landmark_points_[k], (*landmarks)[k]});
                if (rigid[k]) seen_rigid.push_back(seen.back());
            }
    }
    const icp::RobustKernel landmark_kernel{icp::KernelType::Huber,
                                            float(config_.landmark_kernel_px)};
    const double landmark_variance_ratio =
        config_.landmark_weight * (1.5e-3 / 1.5) * (1.5e-3 / 1.5);
    // The colour term, weighted as maximum likelihood against the depth term as the landmarks
    // are: (sigma_depth / sigma_grey)^2 / N per point, sigma_grey = 0.02 of the grey range.
    const icp::RobustKernel photometric_kernel{icp::KernelType::Huber,
                                               float(config_.photometric_kernel)};
    const double photometric_variance_ratio =
        config_.photometric_weight * (1.5e-3 / 0.02) * (1.5e-3 / 0.02);
    const icp::ProjectiveSearch nearest(points, normals, K, 1);
    const icp::SubpixelProjectiveSearch subpixel(points, normals, K, 0.01f, nearest);
    const icp::CorrespondenceSearch& search =
        config_.subpixel_lookup ? static_cast<const icp::CorrespondenceSearch&>(subpixel)
                                : static_cast<const icp::CorrespondenceSearch&>(nearest);
    icp::DataTermConfig dc;
    dc.plane_weight = 1.0;
    dc.point_weight = 0.0;
    dc.kernel = icp::RobustKernel{icp::KernelType::Tukey, float(config_.kernel_scale)};
    dc.max_distance = float(config_.max_distance);
    // A vertex whose normal disagrees with the data's (facing away, a lip rolled in, hidden
    // behind the nose) is matched to whatever hides it: left out.
    dc.max_normal_angle_deg = config_.max_normal_angle_deg;
    icp::SolverConfig sc;
    sc.min_residuals = 20;
    sc.tolerance = 1e-4;
    // Rigid: the pose alone on the rigid vertices.
    {
        icp::PointToTargetTerm data(search, dc, 1.0 / double(rigid_points_.size()), rigid_points_);
        icp::DampingTerm damping(config_.damping * 1e-9);
        icp::ProjectedLandmarkTerm marks(view, seen_rigid,
                                         landmark_variance_ratio / double(rigid_points_.size()),
                                         landmark_kernel);
        std::vector<icp::Term*> terms = {&data, &damping};
        if (config_.rigid_landmarks && seen_rigid.size() >= 3) terms.push_back(&marks);
        std::vector<PhotometricTerm::Observation> rigid_colour;
        if (photometric.grey && config_.rigid_photometric) {
            std::vector<char> is_rigid(data_points_, 0);
            for (size_t i : rigid_points_) is_rigid[i] = 1;
            for (const auto& [i, c] : photometric.points)
                if (is_rigid[i]) rigid_colour.push_back({i, c});
        }
        PhotometricTerm colour(
            view, photometric.grey ? *photometric.grey : Image<float>(), rigid_colour,
            photometric_variance_ratio / double(rigid_points_.size()), photometric_kernel);
        if (!rigid_colour.empty()) terms.push_back(&colour);
        model_.set_frozen(true, true);
        sc.max_iterations = config_.rigid_iterations * iterations_scale;
        r.iterations += icp::minimise(model_, terms, sc).iterations;
    }
    // Joint: pose and expression (and identity while calibrating, with a kernel 1.5x as wide:
    // an unknown identity leaves whole regions of the face millimetres off at first, and a
    // tight kernel drops the very matches that would move it; measured on ICT, unknown
    // identity, calibrate 10, two sequences: 7.0 mm face error at 1x, 5.0 mm at 1.5x, 5.2 mm at
    // 2x, with one sequence at 2 mm and the other at 8 mm).
    const bool free_identity = calibrating_ && temporal;
    if (free_identity) dc.kernel.scale *= 1.5f;
    std::vector<size_t> data_points;
    if (data_points_ < model_.size())
        for (size_t i = 0; i < data_points_; ++i) data_points.push_back(i);
    icp::PointToTargetTerm data(search, dc, 1.0 / double(data_points_), data_points);
    icp::ProjectedLandmarkTerm marks(view, seen, landmark_variance_ratio / double(data_points_),
                                     landmark_kernel);
    const std::vector<int> ex = model_.expression_parameters();
    // A weight change of 0.1 between frames costs as a (0.025 mm)^2 mean residual; the l1 prior
    // as (0.035 mm)^2 per unit of total weight: light, since an expression with a small support
    // (a blink) moves few vertices and a heavier prior holds it back (measured on the built-in
    // face: weight RMSE 0.27 at 30x these, 0.076 here, 0.117 without either).
    icp::GaussianPrior smooth(
        ex, predicted_.size() == previous_.weights.size() ? predicted_ : previous_.weights,
        Eigen::MatrixXd::Identity(int(ex.size()), int(ex.size())),
        temporal ? config_.temporal_weight * 6e-8 : 0.0, "temporal");
    icp::L1Prior sparse(ex, config_.sparsity_weight * 1.2e-9, "sparsity");
    icp::DampingTerm damping(config_.damping * 1e-9);
    // Identity shapes are PCA components at +1 standard deviation: a unit Gaussian on them, a
    // standard deviation costing as a (0.1 mm)^2 mean residual.
    std::vector<int> id;
    for (int j = 0; j < rig_->identities(); ++j) id.push_back(6 + rig_->expressions() + j);
    icp::GaussianPrior identity_prior(id, Eigen::VectorXd::Zero(int(id.size())),
                                      Eigen::MatrixXd::Identity(int(id.size()), int(id.size())),
                                      1e-8, "identity_prior");
    std::vector<icp::Term*> terms = {&data, &sparse, &damping};
    if (temporal) terms.push_back(&smooth);
    // The identity is free while calibrating, once a first frame has locked the pose.
    if (free_identity && !id.empty()) terms.push_back(&identity_prior);
    // The scale: a Gaussian about 1, a standard deviation (scale_sigma) costing as the
    // identity's does.
    icp::GaussianPrior scale_prior(
        {model_.scale_parameter()}, Eigen::VectorXd::Ones(1), Eigen::MatrixXd::Identity(1, 1),
        1e-8 / (config_.scale_sigma * config_.scale_sigma), "scale_prior");
    if (free_identity && config_.calibrate_scale) terms.push_back(&scale_prior);
    if (!seen.empty()) terms.push_back(&marks);
    std::vector<PhotometricTerm::Observation> colour_points;
    for (const auto& [i, c] : photometric.points) colour_points.push_back({i, c});
    const Image<float> no_image;
    PhotometricTerm colour(view, photometric.grey ? *photometric.grey : no_image, colour_points,
                           photometric_variance_ratio / double(data_points_), photometric_kernel);
    if (photometric.grey && !colour_points.empty()) terms.push_back(&colour);
    model_.set_frozen(false, !free_identity, !(free_identity && config_.calibrate_scale));
    sc.max_iterations = config_.full_iterations * iterations_scale;
    if (config_.alternate_rounds <= 0) {
        r.iterations += icp::minimise(model_, terms, sc).iterations;
    } else {
        // Alternation (for measuring against the joint solve): the weights (and identity,
        // calibrating) with the pose held, then the pose with them held, round by round.
        const int rounds = config_.alternate_rounds;
        sc.max_iterations = std::max(1, sc.max_iterations / (2 * rounds));
        for (int k = 0; k < rounds; ++k) {
            model_.set_pose_frozen(true);
            r.iterations += icp::minimise(model_, terms, sc).iterations;
            model_.set_pose_frozen(false);
            model_.set_frozen(true, true, true);
            r.iterations += icp::minimise(model_, terms, sc).iterations;
            model_.set_frozen(false, !free_identity, !(free_identity && config_.calibrate_scale));
        }
    }
    const icp::TermReport tr = data.report(model_);
    r.rmse_mm = 1e3 * tr.rmse;
    r.matches = tr.inliers;
    r.state = model_.get();
    r.face_found = r.matches >= 20;
    r.identity_fitted = free_identity;
    r.landmarks = int(seen.size());
    if (photometric.grey && !colour_points.empty()) {
        const icp::TermReport cr = colour.report(model_);
        r.photometric = int(colour_points.size());
        r.photometric_rmse = cr.rmse;
    }
    if (!seen.empty()) {
        double e2 = 0;
        for (const auto& o : seen) {
            Eigen::Vector2d uv;
            e2 +=
                view.project(model_.point(o.model_point), uv) ? (uv - o.pixel).squaredNorm() : 0.0;
        }
        r.landmark_rmse_px = std::sqrt(e2 / double(seen.size()));
    }
    return r;
}

FaceTracker::Photometric FaceTracker::photometric_points(const Intrinsics& K,
                                                         const Image<float>& grey) {
    Photometric out;
    // Not while calibrating: the texture is sampled at model points that the identity and scale
    // move, and it would hold them where the first frames' identity put them (measured on the
    // built-in face at scale 1.06: calibrated 1.033 with the term, 1.056 without).
    if (calibrating_ || !(config_.photometric_weight > 0) || grey.empty() ||
        previous_grey_.empty() || previous_grey_.width != grey.width ||
        previous_grey_.height != grey.height)
        return out;
    out.grey = &grey;
    model_.set(previous_);
    for (size_t i = 0; i < data_points_; i += size_t(std::max(1, config_.photometric_stride))) {
        const Eigen::Vector3d p = model_.point(i), n = model_.normal(i);
        // Facing the camera (a grazing view smears the texture), and not hidden: the previous
        // frame's depth at its pixel within 5 mm of it.
        if (!(n.dot(p.normalized()) < -0.3) || !(p.z() > 0)) continue;
        const double u = K.fx * p.x() / p.z() + K.cx, v = K.fy * p.y() / p.z() + K.cy;
        const int iu = int(std::lround(u)), iv = int(std::lround(v));
        if (iu < 0 || iv < 0 || iu >= previous_depth_.width || iv >= previous_depth_.height)
            continue;
        const float d = previous_depth_(iu, iv);
        if (!(d > 0) || std::abs(double(d) - p.z()) > 0.005) continue;
        double c = 0;
        Eigen::Vector2d g;
        if (!icp::sample_with_gradient(previous_grey_, u, v, c, g)) continue;
        // The model's texture: a running mean over the last photometric_memory frames.
        const int frames = texture_count_[i] =
            std::min(texture_count_[i] + 1, std::max(1, config_.photometric_memory));
        texture_[i] += (c - texture_[i]) / double(frames);
        out.points.emplace_back(i, texture_[i]);
    }
    return out;
}

FaceFrameResult FaceTracker::track(const DepthImage& depth, const Intrinsics& K,
                                   const std::optional<Eigen::Vector4i>& roi,
                                   const Landmarks2D* landmarks, const ColorImage* color) {
    const auto t0 = std::chrono::steady_clock::now();
    if (landmarks && landmarks->size() != landmark_points_.size())
        throw std::invalid_argument("face tracker: " + std::to_string(landmarks->size()) +
                                    " 2D landmarks for a model of " +
                                    std::to_string(landmark_points_.size()));
    DepthImage d = depth;
    if (roi) {
        const Eigen::Vector4i& b = *roi;
        for (int v = 0; v < d.height; ++v)
            for (int u = 0; u < d.width; ++u)
                if (u < b[0] || v < b[1] || u >= b[0] + b[2] || v >= b[1] + b[3]) d(u, v) = 0;
    }
    const Image<uint8_t> mask = trackers::segment_nearest_blob(d, nullptr, config_.segment);
    FaceFrameResult r;
    r.state = previous_;
    if (mask.empty()) {
        have_previous_ = false;
        previous_grey_ = Image<float>();
        return r;
    }
    if (color && (color->width != d.width || color->height != d.height))
        throw std::invalid_argument("face tracker: a colour image of " +
                                    std::to_string(color->width) + "x" +
                                    std::to_string(color->height) + " for depth of " +
                                    std::to_string(d.width) + "x" + std::to_string(d.height));
    // The grey image over the face's pixels and a margin (the face moves a few pixels a frame).
    Image<float> grey;
    if (color && config_.photometric_weight > 0) {
        Eigen::Vector4i box(d.width, d.height, -1, -1);
        for (int v = 0; v < d.height; ++v)
            for (int u = 0; u < d.width; ++u)
                if (mask(u, v))
                    box = Eigen::Vector4i(std::min(box[0], u), std::min(box[1], v),
                                          std::max(box[2], u), std::max(box[3], v));
        box += Eigen::Vector4i(-20, -20, 20, 20);
        grey = grey_image(*color, config_.photometric_blur_px, &box);
    }
    const Photometric photometric = have_previous_ ? photometric_points(K, grey) : Photometric();
    // The face's points and normals (central differences, facing the camera).
    PointMap points(d.width, d.height, invalid_point()),
        normals(d.width, d.height, invalid_point());
    for (int v = 0; v < d.height; ++v)
        for (int u = 0; u < d.width; ++u)
            if (mask(u, v)) {
                points(u, v) = K.backproject(float(u), float(v), d(u, v));
            }
    // Differences over +-3 pixels: sensor noise (~1.5 mm at arm's length) on a face's gentle
    // slopes would otherwise tilt the normals by tens of degrees.
    const int h = 3;
    for (int v = h; v + h < d.height; ++v)
        for (int u = h; u + h < d.width; ++u) {
            const auto& l = points(u - h, v);
            const auto& rr = points(u + h, v);
            const auto& t = points(u, v - h);
            const auto& b = points(u, v + h);
            if (!valid(points(u, v)) || !valid(l) || !valid(rr) || !valid(t) || !valid(b)) continue;
            if ((rr - l).norm() > 0.05f || (b - t).norm() > 0.05f) continue;  // across an edge
            Eigen::Vector3f n = (rr - l).cross(b - t);
            if (!(n.norm() > 0)) continue;
            n.normalize();
            if (n.dot(points(u, v)) > 0) n = -n;
            normals(u, v) = n;
        }
    FaceState start = previous_;
    // The anchor of a first frame: the nose tip, the data point nearest the camera (the mean of
    // the nearest 0.2 % of the points, so that one noisy pixel does not decide) and the face
    // vertex farthest along the model's front (+z).
    Eigen::Vector3d anchor = Eigen::Vector3d::Zero();
    if (!have_previous_) {
        std::vector<std::pair<float, Eigen::Vector3f>> near;
        for (const auto& p : points.data)
            if (valid(p)) near.emplace_back(p.z(), p);
        if (near.empty()) {
            have_previous_ = false;
            return r;
        }
        const size_t k = std::max<size_t>(5, near.size() / 500);
        std::partial_sort(near.begin(), near.begin() + long(std::min(k, near.size())), near.end(),
                          [](const auto& a, const auto& b) { return a.first < b.first; });
        anchor.setZero();
        for (size_t i = 0; i < std::min(k, near.size()); ++i)
            anchor += near[i].second.cast<double>();
        anchor /= double(std::min(k, near.size()));
        const auto shape = rig_->shape(Eigen::VectorXd(), previous_.identity);
        Eigen::Vector3d tip = shape[size_t(model_.vertices()[0])].cast<double>();
        for (size_t i = 0; i < data_points_; ++i) {
            const size_t v = size_t(model_.vertices()[i]);
            if (shape[v].z() > tip.z()) tip = shape[v].cast<double>();
        }
        tip *= previous_.scale;
        start.pose = Eigen::Isometry3d::Identity();
        start.pose.linear() = config_.facing_camera ? facing_camera() : Eigen::Matrix3d::Identity();
        start.pose.translation() = anchor - start.pose.linear() * tip;
        start.weights = Eigen::VectorXd::Zero(rig_->expressions());
    }
    predicted_ = previous_.weights;
    if (have_previous_ && velocity_.size() == predicted_.size() && config_.temporal_velocity != 0)
        predicted_ =
            (previous_.weights + config_.temporal_velocity * velocity_).cwiseMax(0.0).cwiseMin(1.0);
    if (have_previous_) {
        start.weights = predicted_;
        r = solve(points, normals, K, start, true, 1, landmarks, photometric);
    } else {
        // First frame (or after the face was lost): a few head turns, longer iterations; the
        // best by RMSE with unmatched vertices counted against it.
        auto score = [&](const FaceFrameResult& c) {
            return c.rmse_mm + 5.0 * (1.0 - double(c.matches) / double(data_points_));
        };
        bool first = true;
        for (double yaw : {0.0, -0.45, 0.45})
            for (double pitch : {0.0, -0.25, 0.25}) {
                FaceState s = start;
                s.pose.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()).matrix() *
                                  Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX()).matrix() *
                                  start.pose.linear();
                // Turned about the nose tip, which stays where it is.
                s.pose.translation() = anchor + s.pose.linear() * start.pose.linear().transpose() *
                                                    (start.pose.translation() - anchor);
                FaceFrameResult c = solve(points, normals, K, s, false, 4, landmarks, photometric);
                if (first || (c.face_found && score(c) < score(r))) r = c;
                first = false;
            }
    }
    if (have_previous_ && recent_rmse_.size() >= 5 &&
        r.rmse_mm > config_.fail_ratio * median(recent_rmse_)) {
        FaceState neutral = previous_;
        neutral.weights.setZero();
        FaceFrameResult again =
            solve(points, normals, K, neutral, false, 1, landmarks, photometric);
        if (again.face_found && again.rmse_mm < r.rmse_mm) {
            r = again;
            r.reinitialised = true;
            ++reinitialisations_;
        }
    }
    if (r.face_found) {
        // The weights' velocity, a running mean (from the second tracked frame on).
        const double beta = std::clamp(config_.temporal_velocity_memory, 0.0, 1.0);
        if (have_previous_ && !r.reinitialised && velocity_.size() == r.state.weights.size())
            velocity_ = beta * velocity_ + (1 - beta) * (r.state.weights - previous_.weights);
        else if (have_previous_ && !r.reinitialised)
            velocity_ = r.state.weights - previous_.weights;
        else
            velocity_.resize(0);
        // Only frames whose identity was fitted count (not the first, which holds it).
        if (calibrating_ && r.identity_fitted) identity_samples_.push_back(r.state);
        previous_ = r.state;
        have_previous_ = true;
        previous_grey_ = grey;
        if (!grey.empty()) previous_depth_ = d;
        recent_rmse_.push_back(r.rmse_mm);
        if (recent_rmse_.size() > 30) recent_rmse_.erase(recent_rmse_.begin());
    }
    r.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    return r;
}

}  // namespace vscan::face
