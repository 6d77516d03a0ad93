#pragma once
/// @brief Raycasting the TSDF into the model prediction that the next frame is tracked against.
#include <Eigen/Geometry>

#include "io/image.hpp"
#include "io/intrinsics.hpp"
#include "tsdf/volume.hpp"

namespace vscan::raycast {

/// Surface seen from a camera: world-frame vertices and unit normals (NaN where no surface),
/// and colour. This is what KinectFusion calls the model prediction.
struct Prediction {
    Intrinsics K;
    Eigen::Isometry3d T_world_camera = Eigen::Isometry3d::Identity();
    PointMap vertices;  ///< world frame
    PointMap normals;   ///< world frame, unit, pointing towards the camera
    ColorImage color;
    Image<float> depth;  ///< camera-frame z of the hit, 0 where none (the range estimate)

    /// Sets the camera and sizes the four images to K (keeping their memory where the size is
    /// unchanged); pixel contents are left as they were, for the producer to overwrite.
    void reset(const Intrinsics& camera, const Eigen::Isometry3d& pose) {
        K = camera;
        T_world_camera = pose;
        const size_t n = size_t(camera.width) * size_t(camera.height);
        for (auto* image : {&vertices, &normals}) {
            image->width = camera.width;
            image->height = camera.height;
            image->data.resize(n);
        }
        color.width = depth.width = camera.width;
        color.height = depth.height = camera.height;
        color.data.resize(n);
        depth.data.resize(n);
    }
};

struct RaycastConfig {
    float min_depth = 0.2f;
    float max_depth = 5.0f;
    bool compute_color = true;  ///< trilinear colour at each hit (off saves ~8 lookups a pixel)
    /// Pyramid level of the prediction: 0 casts one ray per pixel of K, 1 casts at K.level(1)
    /// (half width and height, a quarter of the rays). The prediction's K says which.
    int level = 0;
};

/// Casts one ray per pixel (parallel over 16x16 pixel blocks) to the first + to - zero crossing
/// of the TSDF. Each ray starts from a range estimate: when a previous prediction is given, the
/// depth of its nearest vertex that projects into the pixel from the new pose, or that pixel's
/// previous depth where none does (searched forwards or backwards from there; the whole range
/// when the surface is not near it), else the projected bounds of the allocated leaves. Empty tree
/// nodes are jumped over, leaves are crossed in steps of the distance value, and the crossing is
/// refined by interpolation of trilinear samples. Normals from central differences of the TSDF,
/// facing the camera; colour trilinear. A ray that meets a surface's back (- to +) has no hit. The
/// volume must not be integrated into meanwhile.
Prediction raycast(const tsdf::Volume& volume, const Intrinsics& K,
                   const Eigen::Isometry3d& T_world_camera, const RaycastConfig& config = {},
                   const Prediction* previous = nullptr);

/// raycast() into an existing prediction, reusing its images (fresh multi-MB images cost
/// milliseconds in page faults). `out` may be `*previous`: the range estimate is taken from it
/// before any pixel is overwritten, so one Prediction can be raycast in place frame after frame.
///
/// `fused_depth`, when given, is the depth (camera z in metres, 0 where none) of the frame just
/// integrated at T_world_camera, at the prediction's resolution (the scanner's raycast follows
/// each integration at the same pose). It is a second range estimate, and it says where no ray
/// is needed: a pixel where neither the previous prediction nor that frame sees a surface is
/// left empty instead of being marched over its whole range. New surface can appear only where
/// the frame measured it, so what such a pixel could still meet is old surface disoccluded
/// behind a hole of the frame, where the next frame has no point to pair with it either.
void raycast_into(const tsdf::Volume& volume, const Intrinsics& K,
                  const Eigen::Isometry3d& T_world_camera, const RaycastConfig& config,
                  const Prediction* previous, Prediction& out,
                  const Image<float>* fused_depth = nullptr);

}  // namespace vscan::raycast
