#pragma once
/// @brief The hand: a kinematic chain of 26 parameters with a surface of sphere-swept primitives,
/// as a model of the registration core (icp/model.hpp).
///
/// Chain (htrack's, Tagliasacchi et al. 2015): the wrist carries the global pose (rotation R and
/// translation t, 6 DoF); each finger (thumb, index, middle, ring, pinky) has joint 1 with
/// abduction about its local z axis then flexion about its local x, and joints 2 and 3 with
/// flexion about their local x; joint 4 is the fingertip, without a degree of freedom. Bones
/// point along their local +y. Joint j's global frame is G_j = G_parent L_j D_j(theta), L_j its
/// rest transform from the parent, D_j its rotation. The palm faces local -z.
///
/// Surface: sphere-swept primitives (Tkach et al., "Sphere-Meshes for Real-Time Hand Modeling
/// and Tracking", 2016): a "pill" (two spheres and the cone tangent to both) along every finger
/// bone, and a rounded plate (a convex planar quad swept by a sphere) for the palm. Both have an
/// exact closest point in closed form and a smooth (C1) surface, so data-to-model
/// correspondences cost a few dozen primitive tests, no search, and the normal is continuous;
/// htrack's cylinders are not closed at the tips and have edges where the normal jumps.
///
/// Parameters, in poses.csv order (kParameterNames): tx ty tz (metres, camera frame), rx ry rz
/// (radians, R = Rx(rx) Ry(ry) Rz(rz) takes hand coordinates to the camera frame), then per
/// finger abduction, flexion1, flexion2, flexion3 (radians; flexion towards the palm is
/// negative, as in htrack and fingerfist.mat).
#include <array>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "icp/model.hpp"
#include "io/mesh.hpp"

namespace vscan::hand {

inline constexpr int kFingers = 5;
inline constexpr int kAngles = 20;  ///< 4 per finger
inline constexpr int kPoseDim = 26;
/// Joints reported in joints.csv: the wrist, then per finger joints 1-3 and the tip.
inline constexpr int kJointCount = 1 + 4 * kFingers;

enum class Finger { Thumb = 0, Index, Middle, Ring, Pinky };
[[nodiscard]] const std::array<std::string, kFingers>& finger_names();
/// tx, ty, tz, rx, ry, rz, thumb_abduction, thumb_flexion1, ..., pinky_flexion3.
[[nodiscard]] const std::array<std::string, kPoseDim>& parameter_names();
/// wrist, thumb1, thumb2, thumb3, thumb_tip, index1, ..., pinky_tip.
[[nodiscard]] const std::array<std::string, kJointCount>& joint_names();

/// @brief A pose: the wrist's rigid transform (hand -> camera) and the 20 finger angles.
struct HandPose {
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
    Eigen::Vector3d t = Eigen::Vector3d::Zero();
    Eigen::Matrix<double, kAngles, 1> angles = Eigen::Matrix<double, kAngles, 1>::Zero();

    /// The 26 parameters (rx ry rz as XYZ Euler angles of R).
    [[nodiscard]] Eigen::Matrix<double, kPoseDim, 1> parameters() const;
    [[nodiscard]] static HandPose from_parameters(const Eigen::Matrix<double, kPoseDim, 1>& p);
};

/// A sphere-swept primitive on one bone, in that bone's frame (metres): a pill from sphere
/// (a, ra) to sphere (b, rb), or with `plate`, the quad corners[0..3] (convex, planar, in
/// order) swept by a sphere of radius ra.
struct Primitive {
    int bone = 0;
    bool plate = false;
    Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
    double ra = 0, rb = 0;
    std::array<Eigen::Vector3d, 4> corners = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(),
                                              Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
    int finger = -1;  ///< -1: the palm
};

/// @brief The hand's geometry: the chain's bones in rest pose, joint limits and the primitives.
/// Bone 0 is the palm ("Hand", moved by the wrist pose); then per finger (thumb .. pinky) bones
/// 1, 2, 3 and the tip frame 4 (no primitive, no DoF).
struct HandGeometry {
    struct Bone {
        std::string name;
        int parent = -1;
        Eigen::Isometry3d rest = Eigen::Isometry3d::Identity();  ///< from the parent (metres)
        int finger = -1;                                         ///< -1 for the palm
        int joint = 0;                                           ///< 1..4 along the finger
        int first_angle = -1;  ///< index of its first angle in HandPose::angles (-1: none)
        int angles = 0;        ///< 2 (abduction, flexion), 1 (flexion) or 0
    };
    std::vector<Bone> bones;
    std::vector<Primitive> primitives;
    Eigen::Matrix<double, kAngles, 1> lower, upper;  ///< joint limits (radians)
    std::string source = "built-in";                 ///< "built-in" or the calibration file

    /// The bone index of (finger, joint 1..4).
    [[nodiscard]] int bone(Finger f, int joint) const;
    /// The whole hand scaled about the wrist (lengths and radii), as per-user calibration does.
    [[nodiscard]] HandGeometry scaled(double s) const;
    /// Checks the structure (throws std::invalid_argument saying what is wrong).
    void validate() const;
};

/// The built-in hand, defined here: adult proportions (palm 95 mm long and 80 mm wide at the
/// knuckles, middle finger 90 mm), with limits that cover fingerfist.mat's recorded range.
[[nodiscard]] HandGeometry default_hand();
/// Reads htrack's calibration format (default.calib: `name parent` and a 4x4 local transform per
/// joint, its 16 numbers column after column (Eigen's order: the translation is numbers 13-15),
/// lengths in mm, `end_of_skeleton`, then per segment `index r_bottom r_top r2_bottom r2_top`); the
/// `scale` joint is folded into the lengths and radii. Limits are the built-in ones. Throws
/// std::runtime_error naming the file and line.
[[nodiscard]] HandGeometry read_htrack_calibration(const std::string& path);

/// Where the joints are (kJointCount, joint_names() order) for a geometry and pose.
[[nodiscard]] std::vector<Eigen::Vector3d> joint_positions(const HandGeometry& geometry,
                                                           const HandPose& pose);

/// The posed surface as a triangle mesh (each primitive tessellated; they overlap where they
/// meet, which renders and reads like one surface but is not a closed union), with the bone of
/// every vertex in `vertex_bone` if given. `detail` scales the tessellation.
[[nodiscard]] TriMesh hand_mesh(const HandGeometry& geometry, const HandPose& pose,
                                std::vector<int>* vertex_bone = nullptr, int detail = 1);

/// @brief The chain as a core model: block 0 the wrist (rotation retracted as R <- exp(w) R,
/// translation added; columns w then t), blocks 1..20 one angle each, bounded by the limits.
/// Model points are samples of the surface (a few per square centimetre, for the silhouette
/// term), and the analytic surface answers closest points for data-to-model terms.
class HandModel final : public icp::Model {
  public:
    explicit HandModel(HandGeometry geometry, double sample_spacing = 0.006);

    [[nodiscard]] const icp::BlockLayout& layout() const override { return layout_; }
    [[nodiscard]] size_t size() const override { return samples_.size(); }
    [[nodiscard]] Eigen::Vector3d point(size_t i) const override;
    [[nodiscard]] Eigen::Vector3d normal(size_t i) const override;
    void jacobian(size_t i, icp::PointJacobian& J) const override;

    [[nodiscard]] bool has_surface() const override { return true; }
    bool closest_on_surface(const Eigen::Vector3d& query, icp::SurfacePoint& at,
                            Eigen::Vector3d& point, Eigen::Vector3d& normal) const override;
    [[nodiscard]] Eigen::Vector3d surface_point(const icp::SurfacePoint& at) const override;
    void surface_jacobian(const icp::SurfacePoint& at, icp::PointJacobian& J) const override;

    void retract(const Eigen::VectorXd& dx) override;
    [[nodiscard]] std::vector<double> state() const override;
    void set_state(const std::vector<double>& state) override;

    [[nodiscard]] bool bounded() const override { return true; }
    [[nodiscard]] Eigen::VectorXd value() const override;
    [[nodiscard]] Eigen::VectorXd lower() const override;
    [[nodiscard]] Eigen::VectorXd upper() const override;
    [[nodiscard]] double step_size(const Eigen::VectorXd& dx) const override;

    /// Holds the finger angles where they are (bounds pinned), for rigid-only iterations.
    void set_fingers_frozen(bool frozen) { frozen_ = frozen; }

    [[nodiscard]] const HandPose& pose() const { return pose_; }
    void set_pose(const HandPose& pose);
    [[nodiscard]] const HandGeometry& geometry() const { return geometry_; }
    /// Bone b's global frame (hand -> camera) at the current pose.
    [[nodiscard]] const Eigen::Isometry3d& frame(int bone) const { return frames_[size_t(bone)]; }
    /// The closest primitive's signed distance to `query` (negative inside).
    [[nodiscard]] double distance(const Eigen::Vector3d& query) const;
    /// The primitive's endpoints / corners at the current pose (world frame).
    [[nodiscard]] Eigen::Vector3d world(int bone, const Eigen::Vector3d& local) const {
        return frames_[size_t(bone)] * local;
    }
    /// Parameter columns (blocks) that move bone b: 0 (the wrist) and the angles of b and its
    /// ancestors, ascending.
    [[nodiscard]] const std::vector<int>& bone_blocks(int bone) const {
        return bone_blocks_[size_t(bone)];
    }
    /// d (world point p, attached to bone b) / d dx over bone_blocks(b).
    void point_jacobian(int bone, const Eigen::Vector3d& p_world, icp::PointJacobian& J) const;

  private:
    struct Sample {
        int bone;
        Eigen::Vector3d local, normal;  // bone frame
    };
    HandGeometry geometry_;
    icp::BlockLayout layout_;
    HandPose pose_;
    bool frozen_ = false;
    std::vector<Eigen::Isometry3d> frames_;
    std::vector<std::vector<int>> bone_blocks_;
    std::vector<Sample> samples_;
    void update_frames();
};

/// Closest point on a primitive (in its bone's frame) to q (same frame): returns the signed
/// distance, sets the point and the outward normal. Exposed for tests.
double closest_on_primitive(const Primitive& p, const Eigen::Vector3d& q, Eigen::Vector3d& point,
                            Eigen::Vector3d& normal);

}  // namespace vscan::hand
