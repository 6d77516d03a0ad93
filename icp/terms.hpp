#pragma once
/// @brief The core's terms (icp/term.hpp), shared by every model:
///
///   data, model -> target   PointToTargetTerm: model point m_i(x) matched to the closest target
///                           point q (a fixed search), point-to-plane n_q . (m - q) and/or
///                           point-to-point m - q (Chen & Medioni 1992; Besl & McKay 1992)
///   data, target -> model   TargetToModelTerm: data point d matched to the closest point of the
///                           moving model (a search refit to the model every update),
///                           n_m . (m - d) and/or m - d
///   landmarks               LandmarkTerm: m_i(x) - q_i for given pairs
///   priors                  DampingTerm: |dx|^2 (Tikhonov on the step)
///                           GaussianPrior: |L (x_S - mu)|^2 on vector parameters S (temporal
///                           smoothness with L = I and mu the last frame, a PCA pose prior with
///                           L = Sigma^-1/2)
///                           L1Prior: |x_S|_1 (sparse blendshape weights)
///
/// The data terms (MatchTerm) weight each match by a robust kernel (icp/kernels.hpp) fixed at
/// update().
#include <memory>
#include <vector>

#include "icp/correspondence.hpp"
#include "icp/kernels.hpp"
#include "icp/term.hpp"

namespace vscan::icp {

/// Options of the point-matching terms.
struct DataTermConfig {
    double point_weight = 0.0;                      ///< weight of |m - q|^2 within the term
    double plane_weight = 1.0;                      ///< weight of (n . (m - q))^2 (needs normals)
    RobustKernel kernel{KernelType::Tukey, 0.05f};  ///< on |n . (m - q)|, or |m - q| without plane
    float trim_fraction = 0.7f;  ///< Trimmed kernel: share of matches kept per update
    float max_distance = 0.1f;   ///< correspondence gate
    /// Matches whose normals differ by more than this (degrees, both normals known) are
    /// dropped; 180 keeps all.
    double max_normal_angle_deg = 180.0;
};

/// Per match: where it lies, its normal, its robust weight (0: none) and its kernel residual.
struct MatchState {
    Eigen::Vector3d q = Eigen::Vector3d::Zero();
    Eigen::Vector3d n = Eigen::Vector3d::Zero();
    float weight = 0;
    float residual = -1;
    int model_index = -1;  ///< the model point the match's rows are on
    SurfacePoint surface;  ///< or the surface point (Model::has_surface), when its element >= 0
};

/// @brief Robust weights from the matches' kernel residuals (the Trimmed kernel's threshold
/// from this set's own residuals; a negative residual is no match): returns the inlier count
/// and sets the inliers' RMSE. The point-matching terms call it at each update(); a term
/// outside the core that finds its matches its own way can too.
size_t assign_weights(const DataTermConfig& c, std::vector<MatchState>& matches, double& rmse);

/// @brief What the point-matching terms share: per match the target point, its normal, the
/// robust weight and the kernel residual (fixed at update()), and from them the rows, the cost
/// and the report. A derived term finds the matches.
class MatchTerm : public Term {
  public:
    void linearise(const Model& model, NormalEquations& equations) const final;
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd& step) const final;
    [[nodiscard]] TermReport report(const Model& model) const final;
    [[nodiscard]] const std::vector<MatchState>& matches() const { return matches_; }
    [[nodiscard]] DataTermConfig& config() { return config_; }

  protected:
    MatchTerm(const DataTermConfig& config, double weight) : Term(weight), config_(config) {}

    DataTermConfig config_;
    std::vector<MatchState> matches_;
    size_t inliers_ = 0;
    double rmse_ = 0;
};

/// @brief Model points to a fixed target (the source-to-target ICP term).
class PointToTargetTerm final : public MatchTerm {
  public:
    /// `target` must outlive the term; `points` restricts it to those model points (all if empty).
    PointToTargetTerm(const CorrespondenceSearch& target, const DataTermConfig& config,
                      double weight = 1.0, std::vector<size_t> points = {});
    [[nodiscard]] std::string name() const override { return "point_to_target"; }
    void declare(const Model& model, SparsityPattern& pattern) const override;
    void update(const Model& model) override;

  private:
    const CorrespondenceSearch* target_;
    std::vector<size_t> points_;  // matches_ holds one entry per point (or model point)
    [[nodiscard]] size_t model_point(size_t k) const { return points_.empty() ? k : points_[k]; }
};

/// @brief Fixed data points to the closest point of the moving model. A model with an analytic
/// surface (Model::has_surface) answers the closest point itself; otherwise every update refits
/// a k-d tree over the model's current points (its vertices) and matches each data point to the
/// nearest. Rows are those of the matched model or surface point, so the Jacobian is the
/// model's.
class TargetToModelTerm final : public MatchTerm {
  public:
    TargetToModelTerm(PointCloud data, const DataTermConfig& config, double weight = 1.0);
    [[nodiscard]] std::string name() const override { return "target_to_model"; }
    void declare(const Model& model, SparsityPattern& pattern) const override;
    void update(const Model& model) override;

  private:
    void update_surface(const Model& model);
    PointCloud data_;  // matches_ holds one entry per data point
};

/// @brief Model point i to a given target point: E = sum |m_i(x) - q_i|^2.
class LandmarkTerm final : public Term {
  public:
    struct Pair {
        size_t model_point;
        Eigen::Vector3d target;
    };
    LandmarkTerm(std::vector<Pair> pairs, double weight = 1.0)
        : Term(weight), pairs_(std::move(pairs)) {}
    [[nodiscard]] std::string name() const override { return "landmarks"; }
    void declare(const Model& model, SparsityPattern& pattern) const override;
    /// Throws std::out_of_range for a pair naming a model point that does not exist.
    void update(const Model& model) override;
    void linearise(const Model& model, NormalEquations& equations) const override;
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd& step) const override;
    [[nodiscard]] TermReport report(const Model& model) const override;

  private:
    std::vector<Pair> pairs_;
};

/// @brief E = weight |dx|^2 over every parameter: keeps steps short (zero at the linearisation
/// point, so it adds weight x I to H and nothing to g).
class DampingTerm final : public Term {
  public:
    using Term::Term;
    [[nodiscard]] std::string name() const override { return "damping"; }
    void declare(const Model&, SparsityPattern&) const override {}  // diagonal blocks: always
    void linearise(const Model& model, NormalEquations& equations) const override;
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd& step) const override;
};

/// @brief E = weight |L (x_S - mu)|^2 over the model's vector parameters S (Model::value(),
/// additive retraction): a Gaussian prior with square-root information L (|S| columns).
class GaussianPrior final : public Term {
  public:
    GaussianPrior(std::vector<int> parameters, Eigen::VectorXd mean,
                  Eigen::MatrixXd sqrt_information, double weight = 1.0,
                  std::string name = "gaussian_prior");
    [[nodiscard]] std::string name() const override { return name_; }
    void declare(const Model& model, SparsityPattern& pattern) const override;
    /// Throws std::invalid_argument for a model without values (Model::has_values) or a
    /// parameter index beyond its dimension.
    void update(const Model& model) override;
    void linearise(const Model& model, NormalEquations& equations) const override;
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd& step) const override;
    void set_mean(const Eigen::VectorXd& mean) { mean_ = mean; }

  private:
    std::vector<int> parameters_;
    Eigen::VectorXd mean_;
    Eigen::MatrixXd L_;
    std::string name_;
    std::vector<int> blocks_;  // the blocks that hold parameters_, ascending
    [[nodiscard]] Eigen::VectorXd residual(const Model& model) const;
};

/// @brief E = weight sum_{i in S} |x_i| over vector parameters S: a sparsity (l1, lasso) prior,
/// e.g. on blendshape weights so that few expressions explain a frame. It is linear where the
/// signs hold, so it adds weight / 2 sign(x_i) to g (the normal equations' g is half the
/// gradient) and nothing to H; at x_i = 0 the sign is taken as +, which suits parameters
/// bounded below by 0 (the box bounds keep them there).
class L1Prior final : public Term {
  public:
    L1Prior(std::vector<int> parameters, double weight = 1.0, std::string name = "l1_prior")
        : Term(weight), parameters_(std::move(parameters)), name_(std::move(name)) {}
    [[nodiscard]] std::string name() const override { return name_; }
    void declare(const Model&, SparsityPattern&) const override {}  // g only
    /// Throws std::invalid_argument for a model without values or an index beyond its dimension.
    void update(const Model& model) override;
    void linearise(const Model& model, NormalEquations& equations) const override;
    [[nodiscard]] double cost(const Model& model, const Eigen::VectorXd& step) const override;

  private:
    std::vector<int> parameters_;
    std::string name_;
};

}  // namespace vscan::icp
