#pragma once
/// @brief A blendshape face as a model of the registration core (icp/model.hpp).
///
/// e(y, x) = b0 + sum_k x_k d_k + sum_j y_j e_j, moved by the head pose (R, t): the expression
/// weights x_k in [0, 1] (d_k = expression k minus the neutral), the identity weights y_j
/// (e_j = identity shape j minus the neutral, bounded to +-3 standard deviations) fixed after
/// calibration (Weise et al. 2011; Bouaziz et al. 2013). The Jacobian of vertex v is
/// [-[p - t]x | I] for the pose, R d_k(v) per expression and R e_j(v) per identity shape.
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "icp/model.hpp"
#include "io/mesh.hpp"

namespace vscan::face {

/// @brief A rig: the neutral mesh, the expression and identity deltas (same vertex order), and
/// the vertex sets tracking uses. Metres.
struct BlendshapeRig {
    std::vector<Eigen::Vector3f> neutral;
    std::vector<std::array<int, 3>> triangles;
    std::vector<std::string> names;                    ///< expressions, by file stem
    std::vector<std::vector<Eigen::Vector3f>> deltas;  ///< per expression
    std::vector<std::string> identity_names;
    std::vector<std::vector<Eigen::Vector3f>> identity_deltas;
    std::vector<int> face_vertices;   ///< the face area (data term); all vertices if empty
    std::vector<int> rigid_vertices;  ///< without mouth and eyes (the rigid stage); face if empty
    /// Vertices of the 2D landmarks, in the order a landmark file lists them (ICT: the iBUG-68
    /// layout); empty: the model has no landmarks.
    std::vector<int> landmark_vertices;
    /// Indices into landmark_vertices of the landmarks that expressions do not move (eye
    /// corners, nose; ICT's idx_to_rigid_landmark_idx), for the rigid stage.
    std::vector<int> rigid_landmarks;
    std::string source = "built-in";

    [[nodiscard]] int expressions() const { return int(names.size()); }
    [[nodiscard]] int identities() const { return int(identity_names.size()); }
    [[nodiscard]] int landmarks() const { return int(landmark_vertices.size()); }
    /// The mesh at weights x, identity y (either may be empty: zeros), in model coordinates.
    [[nodiscard]] std::vector<Eigen::Vector3f> shape(const Eigen::VectorXd& x,
                                                     const Eigen::VectorXd& y = {}) const;
    /// Throws std::invalid_argument saying what is inconsistent.
    void validate() const;
};

/// The built-in face, made here: a head-like surface (an ellipsoid with brow ridge, nose,
/// cheeks, lips and chin) and ten expressions (jawOpen, mouthSmile_L/R, browUp_L/R, browDown,
/// eyeBlink_L/R, mouthPucker, cheekPuff) as smooth local displacement fields, plus two identity
/// shapes (wider face, longer nose), and 31 landmarks (brows, eye corners and lids, nose,
/// mouth, chin and jaw: the vertices nearest defined points of the neutral). Metres; faces +z,
/// y up.
[[nodiscard]] BlendshapeRig default_face();

/// Reads a folder of OBJ files of one topology: the neutral (`neutral.obj` or ICT's
/// `generic_neutral_mesh.obj`), identity shapes (`identity*.obj`) and expressions (every other
/// `.obj`, named by stem), scaled by `scale` (ICT is in centimetres: 0.01). When the folder has
/// ICT's `vertex_indices.json`, its fitting and rigid vertex sets become face_vertices and
/// rigid_vertices, and only the connected pieces of the mesh that hold face vertices are kept
/// as triangles (the skin; ICT's separate eyeballs, eyelashes and teeth are dropped). Throws
/// std::runtime_error naming the file (and line) of a malformed OBJ or a file of another vertex
/// count.
[[nodiscard]] BlendshapeRig read_blendshape_folder(const std::string& directory, double scale);

/// The head pose and weights of one frame.
struct FaceState {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  ///< model -> camera
    Eigen::VectorXd weights;                                 ///< one per expression
    Eigen::VectorXd identity;                                ///< one per identity shape
    /// The person's scale: the mesh is scale x e(y, x) in model coordinates (about the model's
    /// origin) before the pose. Calibrated with the identity (--calibrate), else 1.
    double scale = 1.0;
};

/// The posed mesh (camera frame when `pose` is the head pose), with vertex normals.
[[nodiscard]] TriMesh face_mesh(const BlendshapeRig& rig, const FaceState& state);

/// @brief The rig as a core model over a subset of its vertices (the model points): block 0 the
/// pose (R <- exp(w) R, t added; columns w then t), then one block of the expression weights
/// (each in [0, 1]) and one of the identity weights (each in [-3, 3]) followed by the scale s
/// (in [0.75, 1.33]; held with the identity). A point is R s e(y, x) + t: its Jacobian is
/// [-[p - t]x | I | s R d_k | s R e_j | R e(y, x)].
class FaceModel final : public icp::Model {
  public:
    FaceModel(const BlendshapeRig& rig, std::vector<int> vertices);

    [[nodiscard]] const icp::BlockLayout& layout() const override { return layout_; }
    [[nodiscard]] size_t size() const override { return vertices_.size(); }
    [[nodiscard]] Eigen::Vector3d point(size_t i) const override { return current_[i]; }
    /// The neutral's vertex normal, turned with the head (expressions do not tilt it): enough
    /// to tell a vertex facing away from the data, such as a lip rolled in.
    [[nodiscard]] Eigen::Vector3d normal(size_t i) const override { return R_ * normals_[i]; }
    void jacobian(size_t i, icp::PointJacobian& J) const override;
    void retract(const Eigen::VectorXd& dx) override;
    [[nodiscard]] std::vector<double> state() const override;
    void set_state(const std::vector<double>& state) override;
    [[nodiscard]] bool bounded() const override { return true; }
    [[nodiscard]] Eigen::VectorXd value() const override;
    [[nodiscard]] Eigen::VectorXd lower() const override;
    [[nodiscard]] Eigen::VectorXd upper() const override;
    [[nodiscard]] double step_size(const Eigen::VectorXd& dx) const override;

    void set(const FaceState& s);
    [[nodiscard]] FaceState get() const;
    /// Holds expression and / or identity weights, and the scale, where they are (bounds
    /// pinned); the scale follows the identity unless given.
    void set_frozen(bool expressions, bool identity) {
        set_frozen(expressions, identity, identity);
    }
    /// Holds the head pose where it is (its six step components pinned to 0): alternating pose
    /// and weights.
    void set_pose_frozen(bool pose) { freeze_pose_ = pose; }
    void set_frozen(bool expressions, bool identity, bool scale) {
        freeze_expressions_ = expressions;
        freeze_identity_ = identity;
        freeze_scale_ = scale;
    }
    [[nodiscard]] const std::vector<int>& vertices() const { return vertices_; }
    /// Parameter indices of the expression weights (for priors on them).
    [[nodiscard]] std::vector<int> expression_parameters() const;
    /// The parameter index of the scale (after the identity weights).
    [[nodiscard]] int scale_parameter() const { return 6 + int(x_.size() + y_.size()); }

  private:
    const BlendshapeRig* rig_;
    std::vector<int> vertices_;
    icp::BlockLayout layout_;
    Eigen::Matrix3d R_ = Eigen::Matrix3d::Identity();
    Eigen::Vector3d t_ = Eigen::Vector3d::Zero();
    Eigen::VectorXd x_, y_;
    double s_ = 1.0;
    bool freeze_expressions_ = false, freeze_identity_ = true, freeze_scale_ = true,
         freeze_pose_ = false;
    std::vector<Eigen::Vector3d> local_, current_;  // per model point: e(y, x) unscaled; camera
    std::vector<Eigen::Vector3d> normals_;          // per model point: neutral, model frame
    void update();
};

}  // namespace vscan::face
