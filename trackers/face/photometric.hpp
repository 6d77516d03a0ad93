#pragma once
/// @brief The face tracker's colour term: model points keep the brightness they had in the
/// previous frame (brightness constancy along the model's own motion: the optical flow of the
/// model's texture between frames, solved for the model's parameters directly).
///
///   r_i = I(pi(m_i(x))) - c_i,   J_i = grad I(pi(m_i))^T (d pi / d p) (d m_i / d x)
///
/// I is the current frame's grey image (bilinear, icp::sample_with_gradient), c_i the grey value
/// the previous frame had at model point i's projection under the previous frame's fit. A
/// robust kernel on |r| drops points that an occlusion or a fit error put on other skin.
#include <vector>

#include "icp/camera_terms.hpp"
#include "icp/kernels.hpp"
#include "icp/term.hpp"
#include "io/image.hpp"

namespace vscan::face {

/// Grey in [0, 1] (the mean of the channels), smoothed by a Gaussian of `blur_sigma` pixels
/// (none at 0) so that the term sees a gradient over more than one pixel. With `box` (x0, y0,
/// x1, y1, inclusive), only the pixels inside it are computed (the rest NaN, which the term's
/// samples refuse), the blur clamped to the box.
[[nodiscard]] Image<float> grey_image(const ColorImage& color, double blur_sigma,
                                      const Eigen::Vector4i* box = nullptr);

class PhotometricTerm final : public icp::Term {
  public:
    struct Observation {
        size_t model_point;
        double value;  ///< the grey value it should see, [0, 1]
    };
    /// `image` must outlive the term.
    PhotometricTerm(icp::PinholeView view, const Image<float>& image,
                    std::vector<Observation> observations, double weight = 1.0,
                    icp::RobustKernel kernel = {});
    [[nodiscard]] std::string name() const override { return "photometric"; }
    void declare(const icp::Model& model, icp::SparsityPattern& pattern) const override;
    /// Fixes each observation's robust weight at its current residual (0 off the image).
    void update(const icp::Model& model) override;
    void linearise(const icp::Model& model, icp::NormalEquations& equations) const override;
    [[nodiscard]] double cost(const icp::Model& model, const Eigen::VectorXd& step) const override;
    [[nodiscard]] icp::TermReport report(const icp::Model& model) const override;

  private:
    icp::PinholeView view_;
    const Image<float>* image_;
    std::vector<Observation> observations_;
    icp::RobustKernel kernel_;
    std::vector<double> weights_;  // robust weight per observation, fixed at update()
    /// The residual of observation k at the model's current parameters; false off the image.
    bool residual(const icp::Model& model, size_t k, double& r, Eigen::Vector2d* uv = nullptr,
                  Eigen::Vector2d* gradient = nullptr) const;
};

}  // namespace vscan::face
