#pragma once
/// @brief Normal equations of a least-squares problem over a block-structured parameter vector
/// (icp/model.hpp BlockLayout), dense for small models and block-sparse for large ones, with
/// a thread-count-independent parallel accumulation and the solves.
///
/// Rows r with Jacobian J over some blocks and IRLS weight w add w J^T J to H and w J^T r to g;
/// the Gauss-Newton step solves H dx = -g. Dense storage is one matrix; sparse storage keeps
/// the upper-triangle blocks (a <= b) that a SparsityPattern declared, once per problem, and
/// solves by Eigen's SimplicialLDLT with the symbolic analysis done once (LinearSolver).
#include <cstddef>
#include <memory>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "icp/linear_system.hpp"
#include "icp/model.hpp"

namespace vscan::icp {

enum class Storage {
    Auto,   ///< dense up to kDenseMaxDim parameters, sparse above
    Dense,  ///< one dim x dim matrix
    Sparse  ///< the declared blocks, SimplicialLDLT
};
inline constexpr int kDenseMaxDim = 256;

/// @brief Which pairs of blocks some residual couples. Built once per problem by the terms
/// (Term::declare), then frozen by the normal equations.
class SparsityPattern {
  public:
    explicit SparsityPattern(int blocks) : rows_(size_t(blocks)) {}
    /// @brief Every pair of `blocks` (ascending, as in PointJacobian) is coupled.
    void add(const std::vector<int>& blocks);
    void add_pair(int a, int b);
    [[nodiscard]] int blocks() const { return int(rows_.size()); }
    /// @brief Block a's coupled blocks b >= a, sorted, unique (call after the last add).
    [[nodiscard]] const std::vector<int>& row(int a) const { return rows_[size_t(a)]; }
    void finalise();

  private:
    std::vector<std::vector<int>> rows_;
};

/// @brief H (symmetric), g, the weighted cost and the residual count of one linearisation.
class NormalEquations {
  public:
    /// @brief Storage::Auto picks by layout.dim(); sparse storage needs `pattern` (finalised).
    NormalEquations(const BlockLayout& layout, Storage storage, const SparsityPattern* pattern);
    /// Copies the equations, not accumulate()'s workspaces.
    NormalEquations(const NormalEquations& other);
    NormalEquations& operator=(const NormalEquations& other);
    NormalEquations(NormalEquations&&) noexcept = default;
    NormalEquations& operator=(NormalEquations&&) noexcept = default;
    ~NormalEquations();

    [[nodiscard]] int dim() const { return layout_->dim(); }
    [[nodiscard]] bool sparse() const { return structure_ != nullptr; }
    [[nodiscard]] const BlockLayout& layout() const { return *layout_; }

    /// @brief Adds rows r (J.rows() residuals) with Jacobian J over `blocks` (columns in their
    /// order) and weight w: H += w J^T J, g += w J^T r, cost += w |r|^2. Throws
    /// std::logic_error if a pair of blocks was not declared (sparse storage).
    void add(const std::vector<int>& blocks, const Eigen::Ref<const Eigen::MatrixXd>& J,
             const Eigen::Ref<const Eigen::VectorXd>& r, double w);
    /// @brief Adds w to the diagonal entries of block b's columns (a Tikhonov prior's H) and
    /// nothing to g.
    void add_diagonal(int block, double w);

    /// @brief Sums fn(i, equations) over i in [0, count) in parallel. The items are cut into a
    /// fixed number of parts that depends only on `count`, each summed in order into its own
    /// partial system, and the partials are added in order: the same result for any number of
    /// threads.
    template <class Fn>
    void accumulate(size_t count, const Fn& fn);

    NormalEquations& operator+=(const NormalEquations& other);
    void set_zero();

    /// @brief The full symmetric H (dense storage, or assembled from the blocks).
    [[nodiscard]] Eigen::MatrixXd dense_matrix() const;
    /// @brief The upper triangle of H as a compressed sparse matrix with the fixed pattern.
    /// `map` caches where each of its values comes from: empty on the first call (which builds
    /// the matrix and fills it), reused by later calls with the same pattern (which only copy).
    void sparse_upper(Eigen::SparseMatrix<double>& upper, std::vector<size_t>& map) const;
    /// @brief H_jj (the diagonal).
    [[nodiscard]] Eigen::VectorXd diagonal() const;

    Eigen::VectorXd g;       ///< sum w J^T r
    double cost = 0;         ///< sum w r^2
    double residual_sq = 0;  ///< sum r^2 (unweighted)
    size_t count = 0;        ///< rows added

  private:
    struct Structure;  // the frozen block pattern (shared by copies)
    const BlockLayout* layout_;
    std::shared_ptr<const Structure> structure_;
    Eigen::MatrixXd H_;           // dense storage: upper triangle accumulated
    std::vector<double> values_;  // sparse storage: the blocks, row-major, Structure's order
    std::unique_ptr<std::vector<NormalEquations>> partials_;  // accumulate's parts 1.., kept
    [[nodiscard]] double* block(int a, int b);
};

template <class Fn>
void NormalEquations::accumulate(size_t count, const Fn& fn) {
    constexpr size_t kParts = 8, kMinItems = 512;
    const size_t parts = std::max<size_t>(1, std::min(kParts, count / kMinItems));
    if (parts == 1) {
        for (size_t i = 0; i < count; ++i) fn(i, *this);
        return;
    }
    // Part 0 goes straight onto these equations, parts 1.. into zeroed workspaces (kept between
    // calls), added after in order: a fixed partition, so the sums do not depend on threads.
    if (!partials_ || partials_->size() != parts - 1) {
        partials_ = std::make_unique<std::vector<NormalEquations>>(parts - 1, *this);
    }
    for (auto& p : *partials_) p.set_zero();
    tbb::parallel_for(tbb::blocked_range<size_t>(0, parts, 1), [&](const auto& r) {
        for (size_t p = r.begin(); p != r.end(); ++p) {
            NormalEquations& target = p == 0 ? *this : (*partials_)[p - 1];
            const size_t begin = p * count / parts, end = (p + 1) * count / parts;
            for (size_t i = begin; i < end; ++i) fn(i, target);
        }
    });
    for (const auto& p : *partials_) *this += p;
}

/// @brief A step of the linearised problem and what the solve saw.
struct SolveStep {
    Eigen::VectorXd dx;
    bool ok = false;            ///< finite step from a non-empty system
    double min_eigenvalue = 0;  ///< of H, dense solves only (0 for sparse)
    double max_eigenvalue = 0;
};

/// @brief Solves (H + lambda diag(H)) dx = -g, keeping what can be reused between solves of one
/// problem (the sparse symbolic factorisation). Parameters marked in `fixed` (bounds that are
/// active) get dx = 0.
///
/// Dense: the truncated eigen-decomposition of icp/linear_system.hpp solve_symmetric (no motion
/// along unobservable directions). Sparse: SimplicialLDLT of H + lambda diag(H) + floor I, with
/// floor = 1e-9 x the mean diagonal so that a direction no residual sees stays at zero instead
/// of making the factorisation fail.
class LinearSolver {
  public:
    LinearSolver();
    ~LinearSolver();
    LinearSolver(const LinearSolver&) = delete;
    LinearSolver& operator=(const LinearSolver&) = delete;
    [[nodiscard]] SolveStep solve(const NormalEquations& equations, double lambda,
                                  const std::vector<char>& fixed);

  private:
    struct Sparse;
    std::unique_ptr<Sparse> sparse_;
};

}  // namespace vscan::icp
