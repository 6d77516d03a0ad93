#pragma once
/// @brief The core's 2D terms: model points seen through a pinhole camera.
///
///   ProjectedLandmarkTerm   r = pi(T_camera_world m_i(x)) - u_i (pixels): 2D landmarks (a face's
///                           detected features, a hand's fingertips), robust kernel on |r|
///   SilhouetteTerm          r = D(pi(T_camera_world m_i(x))) for model points that project
///                           outside the data's mask, D the mask's distance transform (pixels):
///                           model-to-data silhouette agreement (htrack's 2D term), pulling such
///                           points in along -grad D
///
/// pi(p) = (fx p_x / p_z + cx, fy p_y / p_z + cy); its Jacobian d pi / d p =
/// [fx/z, 0, -fx x/z^2; 0, fy/z, -fy y/z^2]. Points behind the camera add no rows.
#include <vector>

#include <Eigen/Geometry>

#include "icp/kernels.hpp"
#include "icp/term.hpp"
#include "io/image.hpp"

namespace vscan::icp {

/// A pinhole camera looking at the model: intrinsics and the world-to-camera pose.
struct PinholeView {
    double fx = 0, fy = 0, cx = 0, cy = 0;
    Eigen::Isometry3d T_camera_world = Eigen::Isometry3d::Identity();

    /// @brief Projects a world point; false behind the camera (z <= 0).
    [[nodiscard]] bool project(const Eigen::Vector3d& p_world, Eigen::Vector2d& uv,
                               Eigen::Matrix<double, 2, 3>* J_world = nullptr) const;
};

/// @brief Bilinear sample of `image` at continuous pixel (x, y) (pixel centres at integers) and
/// its exact gradient (the derivative of the bilinear interpolant, so that finite differences
/// agree); false outside [0, w - 1] x [0, h - 1] or on a NaN neighbour.
[[nodiscard]] bool sample_with_gradient(const Image<float>& image, double x, double y,
                                        double& value, Eigen::Vector2d& gradient);

class ProjectedLandmarkTerm final : public Term {
  public:
    struct Observation {
        size_t model_point;
        Eigen::Vector2d pixel;
    };
    ProjectedLandmarkTerm(PinholeView view, std::vector<Observation> observations,
                          double weight = 1.0, RobustKernel kernel = {});
    [[nodiscard]] std::string name() const override { return "projected_landmarks"; }
    void declare(const Model& model, SparsityPattern& pattern) const override;
    void update(const Model& model) override;
    void linearise(const Model& model, NormalEquations& equations) const override;
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd& step) const override;

  private:
    PinholeView view_;
    std::vector<Observation> observations_;
    RobustKernel kernel_;
    std::vector<double> weights_;  // robust weight per observation, fixed at update()
};

class SilhouetteTerm final : public Term {
  public:
    /// `distance`: per pixel, the distance (pixels) to the nearest pixel of the data's mask, 0
    /// inside it (as cv::distanceTransform of the inverted mask gives); it must outlive the
    /// term. `points` restricts the term to those model points (all if empty).
    SilhouetteTerm(PinholeView view, const Image<float>& distance, double weight = 1.0,
                   std::vector<size_t> points = {});
    [[nodiscard]] std::string name() const override { return "silhouette"; }
    void declare(const Model& model, SparsityPattern& pattern) const override;
    /// Fixes the set of model points that project outside the mask (D > 0).
    void update(const Model& model) override;
    void linearise(const Model& model, NormalEquations& equations) const override;
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd& step) const override;
    [[nodiscard]] TermReport report(const Model& model) const override;

  private:
    PinholeView view_;
    const Image<float>* distance_;
    std::vector<size_t> points_;
    std::vector<size_t> outside_;  // model points outside the mask at the last update
};

}  // namespace vscan::icp
