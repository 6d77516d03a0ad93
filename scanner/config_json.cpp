#include "scanner/config_json.hpp"

namespace vscan::scanner {
namespace {

// Each function lists every field of its config once; the static_assert fails the build when a
// field is added to the struct and not here, so that the checkpoint fingerprint and the report
// cannot miss a setting.

nlohmann::json to_json(const tsdf::VolumeConfig& c) {
    static_assert(field_count<tsdf::VolumeConfig>() == 8, "serialise the new VolumeConfig field");
    return {{"voxel_size", c.voxel_size}, {"truncation", c.truncation},
            {"max_weight", c.max_weight}, {"min_depth", c.min_depth},
            {"max_depth", c.max_depth},   {"weight_falloff", c.weight_falloff},
            {"color_band", c.color_band}, {"vectorised", c.vectorised}};
}

nlohmann::json to_json(const SurfelConfig& c) {
    static_assert(field_count<SurfelConfig>() == 14, "serialise the new SurfelConfig field");
    return {{"min_depth", c.min_depth},
            {"max_depth", c.max_depth},
            {"max_distance", c.max_distance},
            {"max_normal_angle_deg", c.max_normal_angle_deg},
            {"radial_sigma", c.radial_sigma},
            {"stable_confidence", c.stable_confidence},
            {"max_confidence", c.max_confidence},
            {"unstable_window", c.unstable_window},
            {"free_space_margin", c.free_space_margin},
            {"min_cos_view", c.min_cos_view},
            {"predict_radius_scale", c.predict_radius_scale},
            {"integrate_level", c.integrate_level},
            {"predict_level", c.predict_level},
            {"mesh_views", c.mesh_views}};
}

nlohmann::json to_json(const PreprocessConfig& c) {
    static_assert(field_count<PreprocessConfig>() == 8, "serialise the new PreprocessConfig field");
    return {{"levels", c.levels},
            {"bilateral_sigma_space", c.bilateral_sigma_space},
            {"bilateral_sigma_depth", c.bilateral_sigma_depth},
            {"bilateral_radius", c.bilateral_radius},
            {"min_depth", c.min_depth},
            {"max_depth", c.max_depth},
            {"pyramid_depth_gate", c.pyramid_depth_gate},
            {"normal_max_slope_deg", c.normal_max_slope_deg}};
}

nlohmann::json to_json(const icp::ProjectiveIcpConfig& c) {
    static_assert(field_count<icp::ProjectiveIcpConfig>() == 13,
                  "serialise the new ProjectiveIcpConfig field");
    return {{"iterations", c.iterations},
            {"max_distance", c.max_distance},
            {"max_normal_angle_deg", c.max_normal_angle_deg},
            {"huber_delta", c.huber_delta},
            {"tolerance", c.tolerance},
            {"deterministic", c.deterministic},
            {"color_weight", c.color_weight},
            {"color_huber_delta", c.color_huber_delta},
            {"frame_color_weight", c.frame_color_weight},
            {"color_discontinuity", c.color_discontinuity},
            {"color_max_level", c.color_max_level},
            {"noise_weighting", c.noise_weighting},
            {"noise_max_level", c.noise_max_level}};
}

nlohmann::json to_json(const raycast::RaycastConfig& c) {
    static_assert(field_count<raycast::RaycastConfig>() == 4,
                  "serialise the new RaycastConfig field");
    return {{"min_depth", c.min_depth},
            {"max_depth", c.max_depth},
            {"compute_color", c.compute_color},
            {"level", c.level}};
}

nlohmann::json to_json(const TrackingGates& c) {
    static_assert(field_count<TrackingGates>() == 8, "serialise the new TrackingGates field");
    return {{"min_inlier_ratio", c.min_inlier_ratio},
            {"max_rmse", c.max_rmse},
            {"max_rmse_wide_overlap", c.max_rmse_wide_overlap},
            {"wide_overlap_ratio", c.wide_overlap_ratio},
            {"min_eigenvalue", c.min_eigenvalue},
            {"max_translation", c.max_translation},
            {"max_rotation_deg", c.max_rotation_deg},
            {"fps", c.fps}};
}

nlohmann::json to_json(const RecoveryConfig& c) {
    static_assert(field_count<RecoveryConfig>() == 4, "serialise the new RecoveryConfig field");
    return {{"enabled", c.enabled},
            {"max_distance", c.max_distance},
            {"max_normal_angle_deg", c.max_normal_angle_deg},
            {"iterations", c.iterations}};
}

}  // namespace

nlohmann::json to_json(const ScanConfig& c) {
    static_assert(field_count<ScanConfig>() == 11, "serialise the new ScanConfig field");
    return {{"map", map_kind_name(c.map)},    {"min_depth", c.min_depth},
            {"max_depth", c.max_depth},       {"volume", to_json(c.volume)},
            {"surfels", to_json(c.surfels)},  {"preprocess", to_json(c.preprocess)},
            {"icp", to_json(c.icp)},          {"rolling_shutter_ms", c.rolling_shutter_ms},
            {"raycast", to_json(c.raycast)},  {"gates", to_json(c.gates)},
            {"recovery", to_json(c.recovery)}};
}

std::string first_difference(const nlohmann::json& a, const nlohmann::json& b,
                             const std::string& path) {
    if (a.is_object() && b.is_object()) {
        const auto child = [&](const std::string& key) {
            return path.empty() ? key : path + "." + key;
        };
        for (const auto& [key, value] : a.items()) {
            if (!b.contains(key)) return child(key);
            std::string d = first_difference(value, b.at(key), child(key));
            if (!d.empty()) return d;
        }
        for (const auto& [key, value] : b.items())
            if (!a.contains(key)) return child(key);
        return {};
    }
    return a == b ? std::string() : (path.empty() ? std::string("(the whole value)") : path);
}

}  // namespace vscan::scanner
