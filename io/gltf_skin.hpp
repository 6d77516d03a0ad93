#pragma once
/// @brief glTF 2.0 binary (.glb) of a skinned mesh posed by a joint hierarchy, optionally
/// animated (e.g. the hand tracker's kinematic hand model, one pose per frame). The files play in
/// glTF viewers and pass the Khronos glTF-Validator without errors or warnings. Atomic.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace vscan {

struct SkinJoint {
    std::string name;
    /// Index of an earlier joint, -1 for the root (exactly one root: joint 0).
    int parent = -1;
    /// Rest pose, local (relative to the parent; the root's is relative to the model frame).
    Eigen::Vector3d rest_translation = Eigen::Vector3d::Zero();  // metres
    Eigen::Quaterniond rest_rotation = Eigen::Quaterniond::Identity();
};

struct SkinnedMesh {
    /// Bind (rest) pose, in the model frame (the frame of the root joint's parent).
    std::vector<Eigen::Vector3f> positions;
    /// One per vertex; written normalised (a zero or non-finite one becomes +z).
    std::vector<Eigen::Vector3f> normals;
    /// Empty (none) or one per vertex.
    std::vector<Eigen::Vector3<uint8_t>> colors;
    /// Empty: the vertices are written as points.
    std::vector<std::array<uint32_t, 3>> triangles;
    /// Per vertex: the single joint it moves with (weight 1).
    std::vector<int> joint;
    std::vector<SkinJoint> joints;
};

struct SkinAnimation {
    /// Seconds, strictly increasing (also once rounded to float). Written relative to the first,
    /// so the animation starts at 0 whatever the clock (e.g. sensor timestamps).
    std::vector<double> times;
    /// [frame][joint]: the joint's local rotation at that frame (replaces rest_rotation).
    std::vector<std::vector<Eigen::Quaterniond>> rotations;
    /// [frame]: the root joint's local translation (replaces its rest_translation); the other
    /// joints keep their rest translations.
    std::vector<Eigen::Vector3d> root_translations;
};

/// Writes `mesh` bound to a skin of `mesh.joints` (inverse bind matrices from the rest pose:
/// the mesh is drawn as given when the joints are at rest) and, if animation.times is non-empty,
/// an animation "tracking" with a (linear) rotation channel per joint and a translation channel
/// on the root. Nodes 0..J-1 are the joints (in order, named as given), node J the mesh; the
/// scene holds the mesh node and the root joint. Quaternions are written normalised (and each
/// joint's kept in one hemisphere from frame to frame, so interpolation takes the short way).
/// Throws std::invalid_argument naming `path` on inconsistent sizes, no vertices, a bad parent
/// or joint index, a triangle index out of range, non-finite values, zero quaternions or times
/// that do not increase; nothing is written then.
void write_glb_skinned(const std::string& path, const SkinnedMesh& mesh,
                       const SkinAnimation& animation = {});

}  // namespace vscan
