#pragma once
/// @brief glTF 2.0 binary (.glb) of a blendshape (morph-target) mesh, optionally animated by
/// per-frame target weights and a rigid pose (e.g. the face tracker's face.glb). The files play
/// in glTF viewers and pass the Khronos glTF-Validator without errors or warnings. Atomic.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace vscan {

struct MorphMesh {
    /// The neutral shape, in the model frame.
    std::vector<Eigen::Vector3f> positions;
    /// Empty (none written) or one per vertex, of the neutral shape; written normalised (a zero
    /// or non-finite one becomes +z). The targets displace positions only: viewers keep these.
    std::vector<Eigen::Vector3f> normals;
    /// Empty (none) or one per vertex.
    std::vector<Eigen::Vector3<uint8_t>> colors;
    /// Empty: the vertices are written as points.
    std::vector<std::array<uint32_t, 3>> triangles;
    /// Empty (none written) or one per target, written as mesh.extras.targetNames (the common
    /// convention, read by Blender, three.js and Babylon.js).
    std::vector<std::string> target_names;
    /// [target][vertex]: the displacement of the vertex from its neutral position at weight 1.
    /// May be empty (no targets), and a target may be all zero.
    std::vector<std::vector<Eigen::Vector3f>> targets;
};

struct MorphAnimation {
    /// Seconds, strictly increasing (also once rounded to float). Written relative to the first,
    /// so the animation starts at 0 whatever the clock (e.g. sensor timestamps).
    std::vector<double> times;
    /// [frame][target]: the target weights at that frame (any finite value).
    std::vector<std::vector<float>> weights;
    /// Empty (no translation channel) or [frame]: the node's translation (metres).
    std::vector<Eigen::Vector3d> translations;
    /// Empty (no rotation channel) or [frame]: the node's rotation.
    std::vector<Eigen::Quaterniond> rotations;
};

/// Writes `mesh` with its morph targets (mesh.weights all 0: the neutral shape) on node 0,
/// "mesh", the only node of the scene (no transform of its own) and, if animation.times is
/// non-empty, an animation "tracking" with linear channels on that node: the target weights
/// (when the mesh has targets) and, when given, its translation and rotation. Quaternions are
/// written normalised and kept in one hemisphere from frame to frame (interpolation takes the
/// short way). Throws std::invalid_argument naming `path` on inconsistent sizes (a target not
/// one displacement per vertex, a frame not one weight per target, translations or rotations
/// neither empty nor one per frame, names neither empty nor one per target), no vertices, a
/// triangle index out of range, non-finite values, zero quaternions, times that do not
/// increase, an animation with nothing to animate (no targets and no pose) or a file over the
/// 4 GiB .glb limit; nothing is written then.
void write_glb_morph(const std::string& path, const MorphMesh& mesh,
                     const MorphAnimation& animation = {});

}  // namespace vscan
