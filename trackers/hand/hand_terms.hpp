#pragma once
/// @brief The hand's own terms on the core (icp/term.hpp); the data, silhouette, prior and
/// damping terms are the core's.
///
///   CollisionTerm   r = (r_a + r_b) - |c_a - c_b| for pills of different fingers whose
///                   spheres overlap (c the closest points of their axes, r the radii there):
///                   pushes interpenetrating fingers apart along c_a - c_b (htrack's
///                   finger-finger collision, on sphere-swept primitives)
///
/// and the pose-space prior: a Gaussian over the 20 finger angles, learnt from recorded
/// postures (fingerfist.mat's layout) or the built-in weak one.
#include <string>
#include <vector>

#include "icp/term.hpp"
#include "trackers/hand/hand_model.hpp"

namespace vscan::hand {

class CollisionTerm final : public icp::Term {
  public:
    /// `margin` (metres): pills closer than r_a + r_b + margin already count (0: touching).
    explicit CollisionTerm(double weight = 1.0, double margin = 0.0)
        : Term(weight), margin_(margin) {}
    [[nodiscard]] std::string name() const override { return "collision"; }
    void declare(const icp::Model& model, icp::SparsityPattern& pattern) const override;
    /// Finds the overlapping pairs at the current pose (the model must be a HandModel).
    void update(const icp::Model& model) override;
    void linearise(const icp::Model& model, icp::NormalEquations& equations) const override;
    [[nodiscard]] double cost(const icp::Model& model, const Eigen::VectorXd& step) const override;
    [[nodiscard]] icp::TermReport report(const icp::Model& model) const override;
    /// The deepest penetration at the current pose over all pairs of different fingers (metres,
    /// <= 0 when none touch).
    [[nodiscard]] static double max_penetration(const HandModel& model);

  private:
    struct Contact {
        int bone_a, bone_b;
        Eigen::Vector3d local_a, local_b;  // axis points, bone frames
        double radius_sum;
    };
    double margin_;
    std::vector<Contact> contacts_;
};

/// @brief A Gaussian prior over the finger angles: mean and square-root information L, so that
/// E = |L (theta - mean)|^2 (Mahalanobis).
struct PosePrior {
    Eigen::Matrix<double, kAngles, 1> mean = Eigen::Matrix<double, kAngles, 1>::Zero();
    Eigen::Matrix<double, kAngles, kAngles> sqrt_information =
        Eigen::Matrix<double, kAngles, kAngles>::Identity();
    std::string source = "built-in";
};
/// The built-in prior: independent angles about a relaxed hand (slightly flexed), 0.6 rad
/// standard deviation: a weak pull towards plausible poses where the data says nothing.
[[nodiscard]] PosePrior default_pose_prior();
/// Learns the prior from postures (26 values per row, fingerfist.mat's layout): the sample mean
/// and covariance of the finger angles, regularised by `ridge` (rad^2) on the diagonal.
[[nodiscard]] PosePrior learn_pose_prior(
    const std::vector<Eigen::Matrix<double, kPoseDim, 1>>& postures, double ridge = 0.01);

}  // namespace vscan::hand
