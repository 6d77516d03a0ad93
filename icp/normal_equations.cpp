#include "icp/normal_equations.hpp"

#include <algorithm>
#include <stdexcept>
#include <string>

#include <Eigen/SparseCholesky>

namespace vscan::icp {

void SparsityPattern::add(const std::vector<int>& blocks) {
    for (size_t i = 0; i < blocks.size(); ++i)
        for (size_t j = i; j < blocks.size(); ++j) add_pair(blocks[i], blocks[j]);
}

void SparsityPattern::add_pair(int a, int b) {
    if (a > b) std::swap(a, b);
    rows_[size_t(a)].push_back(b);
}

void SparsityPattern::finalise() {
    for (auto& row : rows_) {
        std::sort(row.begin(), row.end());
        row.erase(std::unique(row.begin(), row.end()), row.end());
    }
}

/// Block (a, b), a <= b, is stored row-major at values_[start[a] + k ...] where k indexes it in
/// row a; `columns[a]` lists the row's blocks b and `offsets[a]` where each begins.
namespace {

/// local(i, j) = w sum_k J(k, i) J(k, j) for j >= i, local_g = w J^T r; R rows (Dynamic: any).
/// Each row of J is copied to a contiguous column of At, so that the upper triangle grows by
/// unit-stride (vectorised) column updates, one rank-1 update per row.
template <int R>
void local_products(const Eigen::Ref<const Eigen::MatrixXd>& J,
                    const Eigen::Ref<const Eigen::VectorXd>& r, double w, Eigen::MatrixXd& local,
                    Eigen::VectorXd& local_g) {
    const Eigen::Index cols = J.cols(), rows = R == Eigen::Dynamic ? J.rows() : R;
    thread_local Eigen::MatrixXd At;
    At = w * J.transpose();  // cols x rows, each former row contiguous
    local_g.noalias() = At * r;
    for (Eigen::Index j = 0; j < cols; ++j) {
        double* out = local.col(j).data();
        for (Eigen::Index i = 0; i <= j; ++i) out[i] = 0.0;
        for (Eigen::Index k = 0; k < rows; ++k) {
            const double s = J(k, j);
            const double* a = At.col(k).data();
            for (Eigen::Index i = 0; i <= j; ++i) out[i] += s * a[i];
        }
    }
}

/// local = w J^T J (all of it), local_g = w J^T r for an R x C Jacobian, by fixed-size products.
template <int R, int C>
void fixed_products(const Eigen::Ref<const Eigen::MatrixXd>& J,
                    const Eigen::Ref<const Eigen::VectorXd>& r, double w, Eigen::MatrixXd& local,
                    Eigen::VectorXd& local_g) {
    const Eigen::Matrix<double, R, C> A = J;
    const Eigen::Matrix<double, C, R> At = w * A.transpose();
    const Eigen::Matrix<double, C, C> H = At.lazyProduct(A);
    local = H;
    local_g = At * Eigen::Matrix<double, R, 1>(r);
}

}  // namespace

struct NormalEquations::Structure {
    std::vector<std::vector<int>> columns;
    std::vector<std::vector<size_t>> offsets;
    size_t values = 0;
};

NormalEquations::NormalEquations(const BlockLayout& layout, Storage storage,
                                 const SparsityPattern* pattern)
    : layout_(&layout) {
    const bool sparse =
        storage == Storage::Sparse || (storage == Storage::Auto && layout.dim() > kDenseMaxDim);
    g = Eigen::VectorXd::Zero(layout.dim());
    if (!sparse) {
        H_ = Eigen::MatrixXd::Zero(layout.dim(), layout.dim());
        return;
    }
    if (!pattern || pattern->blocks() != layout.blocks())
        throw std::invalid_argument("NormalEquations: sparse storage needs the problem's pattern");
    auto s = std::make_shared<Structure>();
    s->columns.resize(size_t(layout.blocks()));
    s->offsets.resize(size_t(layout.blocks()));
    for (int a = 0; a < layout.blocks(); ++a) {
        std::vector<int> row = pattern->row(a);
        if (row.empty() || row.front() != a) row.insert(row.begin(), a);  // diagonal always
        for (int b : row) {
            s->offsets[size_t(a)].push_back(s->values);
            s->values += size_t(layout.size(a)) * size_t(layout.size(b));
        }
        s->columns[size_t(a)] = std::move(row);
    }
    values_.assign(s->values, 0.0);
    structure_ = std::move(s);
}

NormalEquations::NormalEquations(const NormalEquations& o)
    : g(o.g),
      cost(o.cost),
      residual_sq(o.residual_sq),
      count(o.count),
      layout_(o.layout_),
      structure_(o.structure_),
      H_(o.H_),
      values_(o.values_) {}

NormalEquations& NormalEquations::operator=(const NormalEquations& o) {
    if (this != &o) {
        g = o.g;
        cost = o.cost;
        residual_sq = o.residual_sq;
        count = o.count;
        layout_ = o.layout_;
        structure_ = o.structure_;
        H_ = o.H_;
        values_ = o.values_;
        partials_.reset();
    }
    return *this;
}

NormalEquations::~NormalEquations() = default;

double* NormalEquations::block(int a, int b) {
    const auto& row = structure_->columns[size_t(a)];
    const auto it = std::lower_bound(row.begin(), row.end(), b);
    if (it == row.end() || *it != b)
        throw std::logic_error("NormalEquations: blocks " + std::to_string(a) + " and " +
                               std::to_string(b) + " were not declared in the pattern");
    return values_.data() + structure_->offsets[size_t(a)][size_t(it - row.begin())];
}

void NormalEquations::add(const std::vector<int>& blocks,
                          const Eigen::Ref<const Eigen::MatrixXd>& J,
                          const Eigen::Ref<const Eigen::VectorXd>& r, double w) {
    const BlockLayout& L = *layout_;
    // Checked before anything is written: blocks ascending (the upper triangle is block a <= b)
    // and, with sparse storage, every pair declared.
    int expected_cols = 0;
    for (size_t k = 0; k < blocks.size(); ++k) {
        if (blocks[k] < 0 || blocks[k] >= L.blocks() || (k > 0 && blocks[k] <= blocks[k - 1]))
            throw std::logic_error(
                "NormalEquations: the blocks of a row must ascend, without repeats");
        expected_cols += L.size(blocks[k]);
    }
    if (expected_cols != J.cols() || J.rows() != r.size())
        throw std::logic_error(
            "NormalEquations: the Jacobian's shape does not match its blocks and residuals");
    thread_local std::vector<double*> slots;
    slots.clear();
    if (structure_)
        for (size_t ka = 0; ka < blocks.size(); ++ka)
            for (size_t kb = ka; kb < blocks.size(); ++kb)
                slots.push_back(block(blocks[ka], blocks[kb]));
    // The local w J^T J (upper triangle) and w J^T r once, by coefficient loops (the products
    // are far too small for Eigen's blocked kernels), then scattered block by block.
    const Eigen::Index cols = J.cols(), rows = J.rows();
    thread_local Eigen::MatrixXd local;
    thread_local Eigen::VectorXd local_g;
    local.resize(cols, cols);
    local_g.resize(cols);
    // The shapes of the common models' points (1 or 3 rows over 1-4 blocks of 6: a rigid pose,
    // a deformation-graph vertex) as fixed-size products, unrolled and vectorised; any other
    // shape by the generic loops.
    const bool fixed = (rows == 1 || rows == 3) && cols % 6 == 0 && cols >= 6 && cols <= 24;
    if (fixed) {
        switch (rows * 100 + cols) {
            case 106:
                fixed_products<1, 6>(J, r, w, local, local_g);
                break;
            case 112:
                fixed_products<1, 12>(J, r, w, local, local_g);
                break;
            case 118:
                fixed_products<1, 18>(J, r, w, local, local_g);
                break;
            case 124:
                fixed_products<1, 24>(J, r, w, local, local_g);
                break;
            case 306:
                fixed_products<3, 6>(J, r, w, local, local_g);
                break;
            case 312:
                fixed_products<3, 12>(J, r, w, local, local_g);
                break;
            case 318:
                fixed_products<3, 18>(J, r, w, local, local_g);
                break;
            default:
                fixed_products<3, 24>(J, r, w, local, local_g);
        }
    } else {
        switch (rows) {
            case 1:
                local_products<1>(J, r, w, local, local_g);
                break;
            case 2:
                local_products<2>(J, r, w, local, local_g);
                break;
            case 3:
                local_products<3>(J, r, w, local, local_g);
                break;
            case 4:
                local_products<4>(J, r, w, local, local_g);
                break;
            default:
                local_products<Eigen::Dynamic>(J, r, w, local, local_g);
        }
    }
    int ca = 0;
    size_t slot = 0;
    for (size_t ka = 0; ka < blocks.size(); ++ka) {
        const int a = blocks[ka], na = L.size(a), oa = L.offset(a);
        g.segment(oa, na) += local_g.segment(ca, na);
        int cb = ca;
        for (size_t kb = ka; kb < blocks.size(); ++kb) {
            const int b = blocks[kb], nb = L.size(b);
            if (structure_) {
                double* H = slots[slot++];
                for (int i = 0; i < na; ++i)
                    for (int j = (a == b ? i : 0); j < nb; ++j)
                        H[i * nb + j] += local(ca + i, cb + j);
            } else {
                const int ob = L.offset(b);
                for (int i = 0; i < na; ++i)
                    for (int j = (a == b ? i : 0); j < nb; ++j)
                        H_(oa + i, ob + j) += local(ca + i, cb + j);
            }
            cb += nb;
        }
        ca += na;
    }
    const double r2 = r.squaredNorm();
    cost += w * r2;
    residual_sq += r2;
    count += size_t(rows);
}

void NormalEquations::add_diagonal(int b, double w) {
    const int n = layout_->size(b), o = layout_->offset(b);
    if (structure_) {
        double* H = block(b, b);
        for (int i = 0; i < n; ++i) H[i * n + i] += w;
    } else {
        for (int i = 0; i < n; ++i) H_(o + i, o + i) += w;
    }
}

NormalEquations& NormalEquations::operator+=(const NormalEquations& other) {
    if (structure_)
        for (size_t k = 0; k < values_.size(); ++k) values_[k] += other.values_[k];
    else
        H_ += other.H_;
    g += other.g;
    cost += other.cost;
    residual_sq += other.residual_sq;
    count += other.count;
    return *this;
}

void NormalEquations::set_zero() {
    if (structure_)
        std::fill(values_.begin(), values_.end(), 0.0);
    else
        H_.setZero();
    g.setZero();
    cost = residual_sq = 0;
    count = 0;
}

Eigen::MatrixXd NormalEquations::dense_matrix() const {
    const int n = dim();
    Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
    if (!structure_) {
        H.triangularView<Eigen::Upper>() = H_.triangularView<Eigen::Upper>();
    } else {
        const BlockLayout& L = *layout_;
        for (int a = 0; a < L.blocks(); ++a) {
            const auto& row = structure_->columns[size_t(a)];
            for (size_t k = 0; k < row.size(); ++k) {
                const int b = row[k];
                Eigen::Map<
                    const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
                    Hab(values_.data() + structure_->offsets[size_t(a)][k], L.size(a), L.size(b));
                H.block(L.offset(a), L.offset(b), L.size(a), L.size(b)) = Hab;
            }
        }
    }
    // Only the upper triangle is accumulated (diagonal blocks included): mirror it.
    H.triangularView<Eigen::StrictlyLower>() = H.transpose().triangularView<Eigen::StrictlyLower>();
    return H;
}

void NormalEquations::sparse_upper(Eigen::SparseMatrix<double>& upper,
                                   std::vector<size_t>& map) const {
    if (!map.empty() && upper.nonZeros() == Eigen::Index(map.size())) {
        double* v = upper.valuePtr();
        for (size_t k = 0; k < map.size(); ++k) v[k] = values_[map[k]];
        return;
    }
    // First call: the pattern, each entry's value being its index into values_ (exact in double),
    // read back as the map.
    const BlockLayout& L = *layout_;
    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(values_.size());
    for (int a = 0; a < L.blocks(); ++a) {
        const auto& row = structure_->columns[size_t(a)];
        for (size_t k = 0; k < row.size(); ++k) {
            const int b = row[k], na = L.size(a), nb = L.size(b);
            const size_t base = structure_->offsets[size_t(a)][k];
            for (int i = 0; i < na; ++i)
                for (int j = (a == b ? i : 0); j < nb; ++j)
                    triplets.emplace_back(L.offset(a) + i, L.offset(b) + j,
                                          double(base + size_t(i * nb + j)));
        }
    }
    upper.resize(dim(), dim());
    upper.setFromTriplets(triplets.begin(), triplets.end());
    map.resize(size_t(upper.nonZeros()));
    double* v = upper.valuePtr();
    for (size_t k = 0; k < map.size(); ++k) {
        map[k] = size_t(v[k]);
        v[k] = values_[map[k]];
    }
}

Eigen::VectorXd NormalEquations::diagonal() const {
    if (!structure_) return H_.diagonal();
    Eigen::VectorXd d(dim());
    const BlockLayout& L = *layout_;
    for (int b = 0; b < L.blocks(); ++b) {
        const int n = L.size(b);
        const double* v = values_.data() + structure_->offsets[size_t(b)][0];  // (b, b) first
        for (int i = 0; i < n; ++i) d(L.offset(b) + i) = v[i * n + i];
    }
    return d;
}

struct LinearSolver::Sparse {
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Upper> ldlt;
    bool analysed = false;
    Eigen::SparseMatrix<double> A;
    std::vector<size_t> map;             // A's values from the equations' block storage
    std::vector<Eigen::Index> diagonal;  // where A(j, j) sits in A's values
};

LinearSolver::LinearSolver() = default;
LinearSolver::~LinearSolver() = default;

SolveStep LinearSolver::solve(const NormalEquations& eq, double lambda,
                              const std::vector<char>& fixed) {
    SolveStep step;
    const int n = eq.dim();
    step.dx = Eigen::VectorXd::Zero(n);
    if (eq.count == 0 || n == 0) return step;
    Eigen::VectorXd g = eq.g;
    const bool any_fixed = std::find(fixed.begin(), fixed.end(), 1) != fixed.end();
    if (!eq.sparse()) {
        Eigen::MatrixXd H = eq.dense_matrix();
        if (any_fixed)
            for (int j = 0; j < n; ++j)
                if (fixed[size_t(j)]) {
                    H.row(j).setZero();
                    H.col(j).setZero();
                    g(j) = 0;
                }
        step.ok = solve_symmetric(H, g, lambda, step.dx, step.min_eigenvalue, step.max_eigenvalue);
        return step;
    }
    if (!sparse_) sparse_ = std::make_unique<Sparse>();
    Sparse& s = *sparse_;
    eq.sparse_upper(s.A, s.map);
    if (s.diagonal.size() != size_t(n)) {
        s.diagonal.resize(size_t(n));
        for (int j = 0; j < n; ++j) s.diagonal[size_t(j)] = &s.A.coeffRef(j, j) - s.A.valuePtr();
    }
    const Eigen::VectorXd d = eq.diagonal();
    const double floor = 1e-9 * std::max(d.mean(), 1e-300);
    const double big = 1e12 * std::max(d.maxCoeff(), 1.0);
    for (int j = 0; j < n; ++j) {
        double& a = s.A.valuePtr()[s.diagonal[size_t(j)]];
        a = a * (1.0 + lambda) + floor;
        if (any_fixed && fixed[size_t(j)]) {
            a = big;
            g(j) = 0;
        }
    }
    if (!s.analysed) {
        s.ldlt.analyzePattern(s.A);
        s.analysed = true;
    }
    s.ldlt.factorize(s.A);
    if (s.ldlt.info() != Eigen::Success) return step;
    step.dx = -s.ldlt.solve(g);
    if (any_fixed)
        for (int j = 0; j < n; ++j)
            if (fixed[size_t(j)]) step.dx(j) = 0;
    step.ok = step.dx.allFinite();
    return step;
}

}  // namespace vscan::icp
