// The labelling and clustering of articulated registration: an expansion move by graph cut
// against the enumeration of every move (metric pairwise costs, with and without the
// consistency term), alpha-expansion on two labels against the enumeration of every labelling,
// the energy's three terms on a problem small enough to add up by hand, the tree move (a
// limb's parts relabelled at once) against the enumeration of its groups' labels, mean-shift
// finding planted modes of 6D motions, and the motion space's encoding round trip.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>

#include "trackers/articulate/labelling.hpp"
#include "trackers/articulate/motions.hpp"

namespace vscan::articulate {
namespace {

/// A rows x cols grid, 4-neighbour edges, `labels` labels with data costs uniform in [0, 1).
LabellingProblem grid_problem(int rows, int cols, int labels, std::mt19937& rng) {
    LabellingProblem p;
    p.nodes = rows * cols;
    p.labels = labels;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int i = 0; i < p.nodes * labels; ++i) p.data.push_back(u(rng));
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < cols; ++c) {
            const int i = r * cols + c;
            if (c + 1 < cols) p.edges.push_back({i, i + 1});
            if (r + 1 < rows) p.edges.push_back({i, i + cols});
        }
    return p;
}

/// Per edge weights in [0.2, 0.8): truncated linear w_e min(|a - b|, 2) or Potts w_e [a != b],
/// both metrics (so every expansion move's energy is submodular and exact).
void set_pairwise(LabellingProblem& p, bool potts, std::mt19937& rng) {
    std::uniform_real_distribution<double> u(0.2, 0.8);
    std::vector<double> w;
    for (size_t e = 0; e < p.edges.size(); ++e) w.push_back(u(rng));
    if (potts)
        p.pairwise = [w](int e, int a, int b) { return a == b ? 0.0 : w[size_t(e)]; };
    else
        p.pairwise = [w](int e, int a, int b) {
            return w[size_t(e)] * std::min(std::abs(a - b), 2);
        };
}

/// A partner for about two thirds of (node, label) pairs, never the node itself.
void set_partners(LabellingProblem& p, double weight, std::mt19937& rng) {
    std::uniform_int_distribution<int> node(0, p.nodes - 1), coin(0, 2);
    p.partner.assign(size_t(p.nodes) * size_t(p.labels), -1);
    for (int i = 0; i < p.nodes; ++i)
        for (int l = 0; l < p.labels; ++l) {
            if (coin(rng) == 0) continue;
            int q = node(rng);
            while (q == i) q = node(rng);
            p.partner[size_t(i) * size_t(p.labels) + size_t(l)] = q;
        }
    p.consistency = weight;
}

std::vector<int> random_labels(const LabellingProblem& p, std::mt19937& rng) {
    std::uniform_int_distribution<int> l(0, p.labels - 1);
    std::vector<int> labels(size_t(p.nodes));
    for (int& x : labels) x = l(rng);
    return labels;
}

/// The least true energy over all 2^n moves on alpha from `start` (each node keeps its label
/// or takes alpha), enumerated without the move energy that expansion_move and
/// brute_force_move share.
double best_move_energy(const LabellingProblem& p, int alpha, const std::vector<int>& start) {
    double best = INFINITY;
    std::vector<int> labels(start.size());
    for (unsigned x = 0; x < (1u << p.nodes); ++x) {
        for (int i = 0; i < p.nodes; ++i)
            labels[size_t(i)] = (x >> i) & 1u ? alpha : start[size_t(i)];
        best = std::min(best, energy(p, labels).total());
    }
    return best;
}

/// For every alpha: the graph-cut move reaches the energy of the best of all 2^n moves, as
/// brute_force_move does. Returns how many of the alphas had a move that lowers the energy.
int expect_moves_optimal(const LabellingProblem& p, const std::vector<int>& start) {
    const double e_start = energy(p, start).total();
    int lowering = 0;
    for (int alpha = 0; alpha < p.labels; ++alpha) {
        const double e_true = best_move_energy(p, alpha, start);
        const std::vector<int> best = brute_force_move(p, alpha, start);
        for (int i = 0; i < p.nodes; ++i)  // a move: each node keeps its label or takes alpha
            EXPECT_TRUE(best[size_t(i)] == start[size_t(i)] || best[size_t(i)] == alpha) << i;
        const double e_best = energy(p, best).total();
        // With metric costs the move energy is exact: its minimum is the true energy's.
        EXPECT_NEAR(e_best, e_true, 1e-9) << "alpha " << alpha;
        std::vector<int> moved = start;
        const bool applied = expansion_move(p, alpha, moved);
        const double e_moved = energy(p, moved).total();
        for (int i = 0; i < p.nodes; ++i)
            EXPECT_TRUE(moved[size_t(i)] == start[size_t(i)] || moved[size_t(i)] == alpha) << i;
        EXPECT_LE(e_moved, e_start + 1e-12) << "alpha " << alpha;
        EXPECT_LE(e_moved, e_best + 1e-9) << "alpha " << alpha;
        // When the best move lowers the energy the graph cut finds one as good, and applies it.
        if (e_best < e_start - 1e-9) {
            ++lowering;
            EXPECT_NEAR(e_moved, e_best, 1e-9) << "alpha " << alpha;
            EXPECT_TRUE(applied) << "alpha " << alpha;
        } else {
            EXPECT_EQ(moved, start) << "alpha " << alpha;
        }
        EXPECT_EQ(applied, moved != start) << "alpha " << alpha;
    }
    return lowering;
}

TEST(ExpansionMove, MatchesEnumerationOnAGrid) {
    int lowering = 0;
    for (bool potts : {false, true})
        for (unsigned seed = 1; seed <= 8; ++seed) {
            SCOPED_TRACE(testing::Message()
                         << (potts ? "potts" : "truncated linear") << " seed " << seed);
            std::mt19937 rng(seed);
            LabellingProblem p = grid_problem(3, 4, 4, rng);
            set_pairwise(p, potts, rng);
            // Starts: random, every node on one label, and that after a round of moves.
            lowering += expect_moves_optimal(p, random_labels(p, rng));
            lowering += expect_moves_optimal(p, std::vector<int>(size_t(p.nodes), int(seed % 4)));
            std::vector<int> after = random_labels(p, rng);
            for (int alpha = 0; alpha < p.labels; ++alpha) expansion_move(p, alpha, after);
            lowering += expect_moves_optimal(p, after);
        }
    // The cases that matter are common: of the 192 (problem, start, alpha), 95 have a move
    // that lowers the energy (fewer after a round of moves).
    EXPECT_GT(lowering, 60);
}

TEST(ExpansionMove, MatchesEnumerationWithConsistencyPartners) {
    int lowering = 0;
    for (bool potts : {false, true})
        for (unsigned seed = 1; seed <= 8; ++seed) {
            SCOPED_TRACE(testing::Message()
                         << (potts ? "potts" : "truncated linear") << " seed " << seed);
            std::mt19937 rng(100 + seed);
            LabellingProblem p = grid_problem(3, 4, 4, rng);
            set_pairwise(p, potts, rng);
            set_partners(p, 0.4, rng);
            lowering += expect_moves_optimal(p, random_labels(p, rng));
            lowering += expect_moves_optimal(p, std::vector<int>(size_t(p.nodes), int(seed % 4)));
        }
    EXPECT_GT(lowering, 60);  // 94 of the 128 lower the energy
}

TEST(ExpansionMove, NeverRaisesTheEnergyOfANonMetric) {
    // A quadratic pairwise w (a - b)^2 breaks the triangle inequality: some moves' tables are
    // not submodular and are truncated, so a move may be suboptimal, but it is applied only if
    // the true energy falls.
    for (unsigned seed = 1; seed <= 8; ++seed) {
        std::mt19937 rng(200 + seed);
        LabellingProblem p = grid_problem(3, 4, 4, rng);
        p.pairwise = [](int, int a, int b) { return 0.3 * (a - b) * (a - b); };
        set_partners(p, 0.4, rng);
        std::vector<int> labels = random_labels(p, rng);
        for (int alpha = 0; alpha < p.labels; ++alpha) {
            const double before = energy(p, labels).total();
            const bool applied = expansion_move(p, alpha, labels);
            const double after = energy(p, labels).total();
            if (applied)
                EXPECT_LT(after, before) << "seed " << seed << " alpha " << alpha;
            else
                EXPECT_EQ(after, before) << "seed " << seed << " alpha " << alpha;
        }
    }
}

TEST(ExpansionMove, InactiveLabelsAreNeverExpandedInto) {
    std::mt19937 rng(7);
    LabellingProblem p = grid_problem(3, 4, 4, rng);
    set_pairwise(p, true, rng);
    // Label 2 is by far the cheapest everywhere, but inactive.
    for (int i = 0; i < p.nodes; ++i) p.data[size_t(i) * 4 + 2] = -10;
    p.active = {1, 1, 0, 1};
    std::vector<int> labels(size_t(p.nodes), 0);
    const ExpansionReport r = alpha_expansion(p, labels);
    for (int l : labels) EXPECT_NE(l, 2);
    EXPECT_LE(r.final.total(), r.initial.total());
}

TEST(AlphaExpansion, TwoLabelsPottsReachTheGlobalMinimum) {
    // With two labels and a submodular (Potts) pairwise, a labelling that neither expansion
    // lowers is a global minimum (E(x | x*) + E(x & x*) <= E(x) + E(x*)).
    const int n = 14;
    for (unsigned seed = 1; seed <= 6; ++seed) {
        SCOPED_TRACE(testing::Message() << "seed " << seed);
        std::mt19937 rng(seed);
        LabellingProblem p = grid_problem(2, 7, 2, rng);
        ASSERT_EQ(p.nodes, n);
        // Strong enough smoothing that the minimum is not the per-node best label.
        std::uniform_real_distribution<double> u(0.1, 0.6);
        std::vector<double> w;
        for (size_t e = 0; e < p.edges.size(); ++e) w.push_back(u(rng));
        p.pairwise = [w](int e, int a, int b) { return a == b ? 0.0 : w[size_t(e)]; };
        double global = INFINITY;
        std::vector<int> labels(static_cast<size_t>(n));
        for (unsigned x = 0; x < (1u << n); ++x) {
            for (int i = 0; i < n; ++i) labels[size_t(i)] = int((x >> i) & 1u);
            global = std::min(global, energy(p, labels).total());
        }
        std::vector<std::vector<int>> starts = {std::vector<int>(size_t(n), 0),
                                                std::vector<int>(size_t(n), 1)};
        for (int k = 0; k < 4; ++k) starts.push_back(random_labels(p, rng));
        for (auto& start : starts) {
            const ExpansionReport r = alpha_expansion(p, start, 50);
            EXPECT_NEAR(r.final.total(), global, 1e-9);
            EXPECT_NEAR(energy(p, start).total(), global, 1e-9);
            EXPECT_LT(r.cycles, 50);
        }
    }
}

TEST(AlphaExpansion, EndsWhereNoExpansionMoveLowersTheEnergy) {
    for (unsigned seed = 1; seed <= 4; ++seed) {
        SCOPED_TRACE(testing::Message() << "seed " << seed);
        std::mt19937 rng(300 + seed);
        LabellingProblem p = grid_problem(3, 4, 4, rng);
        set_pairwise(p, seed % 2 == 0, rng);
        set_partners(p, 0.3, rng);
        std::vector<int> labels = random_labels(p, rng);
        const double start = energy(p, labels).total();
        const ExpansionReport r = alpha_expansion(p, labels, 50);
        EXPECT_NEAR(r.initial.total(), start, 1e-12);
        EXPECT_NEAR(r.final.total(), energy(p, labels).total(), 1e-12);
        EXPECT_LT(r.final.total(), start);
        // It went on until a cycle lowered nothing.
        EXPECT_GT(r.moves, 0);
        EXPECT_GE(r.cycles, 2);
        EXPECT_LT(r.cycles, 50);
        for (int alpha = 0; alpha < p.labels; ++alpha)
            EXPECT_GE(best_move_energy(p, alpha, labels), r.final.total() - 1e-9)
                << "alpha " << alpha;
    }
}

/// A tree of four groups of nodes (0: nodes 0-1, 1: 2-3, 2: 4-5, 3: 6; parents -1, 0, 0, 1)
/// and two nodes outside (7, 8); edges inside groups, between each group and its parent, to
/// the outside and between the outside nodes, none between groups that are not parent and
/// child. Pairwise costs: a random table per edge (not a metric), V(l, l) = 0.
LabellingProblem tree_problem(int labels, std::mt19937& rng) {
    LabellingProblem p;
    p.nodes = 9;
    p.labels = labels;
    std::uniform_real_distribution<double> u(0.0, 1.0);
    for (int i = 0; i < p.nodes * labels; ++i) p.data.push_back(u(rng));
    p.edges = {{0, 1}, {2, 3}, {4, 5},          // inside groups
               {1, 2}, {0, 3}, {1, 4}, {3, 6},  // group - parent
               {0, 7}, {5, 8}, {6, 8}, {2, 7},  // to the outside
               {7, 8}};
    std::vector<double> table;
    for (size_t e = 0; e < p.edges.size(); ++e)
        for (int a = 0; a < labels; ++a)
            for (int b = 0; b < labels; ++b) table.push_back(a == b ? 0.0 : u(rng));
    p.pairwise = [table, labels](int e, int a, int b) {
        return table[(size_t(e) * size_t(labels) + size_t(a)) * size_t(labels) + size_t(b)];
    };
    return p;
}

TEST(TreeMove, MatchesEnumerationOfTheGroupsLabels) {
    const std::vector<int> group = {0, 0, 1, 1, 2, 2, 3, -1, -1}, parent = {-1, 0, 0, 1};
    for (unsigned seed = 1; seed <= 10; ++seed) {
        std::mt19937 rng(seed);
        const LabellingProblem p = tree_problem(4, rng);
        const std::vector<int> start = random_labels(p, rng);
        // All labels, and a subset of them, as the candidates.
        for (const std::vector<int>& candidates : {std::vector<int>{0, 1, 2, 3}, {3, 1}}) {
            SCOPED_TRACE(testing::Message()
                         << "seed " << seed << ", " << candidates.size() << " candidates");
            const std::vector<int> moved = tree_move(p, start, group, parent, candidates);
            // Every group takes one candidate; the outside keeps its labels.
            for (int i = 0; i < p.nodes; ++i) {
                if (group[size_t(i)] < 0) {
                    EXPECT_EQ(moved[size_t(i)], start[size_t(i)]) << i;
                    continue;
                }
                EXPECT_NE(std::find(candidates.begin(), candidates.end(), moved[size_t(i)]),
                          candidates.end())
                    << i;
                for (int j = 0; j < p.nodes; ++j) {
                    if (group[size_t(j)] == group[size_t(i)]) {
                        EXPECT_EQ(moved[size_t(j)], moved[size_t(i)]) << i << " " << j;
                    }
                }
            }
            // Its energy is the least over every assignment of candidates to the four groups
            // (no edge joins groups off the tree, so the move's cost is the energy's).
            double best = INFINITY;
            const size_t K = candidates.size();
            for (size_t x = 0; x < K * K * K * K; ++x) {
                std::vector<int> labels = start;
                size_t code = x;
                int pick[4];
                for (int& k : pick) k = candidates[code % K], code /= K;
                for (int i = 0; i < p.nodes; ++i)
                    if (group[size_t(i)] >= 0) labels[size_t(i)] = pick[group[size_t(i)]];
                best = std::min(best, energy(p, labels).total());
            }
            EXPECT_NEAR(energy(p, moved).total(), best, 1e-9);
        }
    }
}

TEST(TreeMove, RefusesAMalformedTree) {
    std::mt19937 rng(1);
    const LabellingProblem p = tree_problem(3, rng);
    const std::vector<int> labels(9, 0), group = {0, 0, 1, 1, 2, 2, 3, -1, -1};
    EXPECT_THROW((void)tree_move(p, labels, group, {0, 0, 0, 1}, {0, 1}), std::invalid_argument);
    EXPECT_THROW((void)tree_move(p, labels, group, {-1, 0, 3, 1}, {0, 1}), std::invalid_argument);
    EXPECT_THROW((void)tree_move(p, labels, group, {-1, 0, 0}, {0, 1}), std::invalid_argument);
    EXPECT_THROW((void)tree_move(p, labels, group, {-1, 0, 0, 1}, {0, 3}), std::invalid_argument);
    EXPECT_THROW((void)tree_move(p, std::vector<int>(8, 0), group, {-1, 0, 0, 1}, {0}),
                 std::invalid_argument);
    // No groups: nothing moves.
    EXPECT_EQ(tree_move(p, labels, std::vector<int>(9, -1), {}, {0, 1}), labels);
}

TEST(Energy, HandComputedTerms) {
    // Three nodes in a path 0 - 1 - 2, two labels.
    LabellingProblem p;
    p.nodes = 3;
    p.labels = 2;
    p.data = {0.1, 0.9,   // node 0
              0.5, 0.2,   // node 1
              0.7, 0.3};  // node 2
    p.edges = {{0, 1}, {1, 2}};
    const double w[2] = {0.25, 0.75};
    p.pairwise = [w](int e, int a, int b) { return a == b ? 0.0 : w[e] * (1 + a); };
    // Partners: node 0 under label 0 names node 2, under label 1 none; node 1 under either
    // label names node 0; node 2 under label 1 names node 1.
    p.partner = {2, -1, 0, 0, -1, 1};
    p.consistency = 2.0;
    {
        // Labels (0, 1, 1): data 0.1 + 0.2 + 0.3; edge 0 (0, 1) costs 0.25 x 1, edge 1 none;
        // node 0 (label 0) names node 2 (label 1): pays; node 1 (label 1) names node 0 (label
        // 0): pays; node 2 (label 1) names node 1 (label 1): consistent.
        const EnergyTerms e = energy(p, {0, 1, 1});
        EXPECT_NEAR(e.data, 0.6, 1e-12);
        EXPECT_NEAR(e.smoothness, 0.25, 1e-12);
        EXPECT_NEAR(e.consistency, 4.0, 1e-12);
        EXPECT_NEAR(e.total(), 4.85, 1e-12);
    }
    {
        // Labels (1, 0, 1): data 0.9 + 0.5 + 0.3; edge 0 (1, 0) costs 0.25 x 2, edge 1 (0, 1)
        // 0.75 x 1; node 0 (label 1) names none; node 1 (label 0) names node 0 (label 1): pays;
        // node 2 (label 1) names node 1 (label 0): pays.
        const EnergyTerms e = energy(p, {1, 0, 1});
        EXPECT_NEAR(e.data, 1.7, 1e-12);
        EXPECT_NEAR(e.smoothness, 1.25, 1e-12);
        EXPECT_NEAR(e.consistency, 4.0, 1e-12);
    }
    {
        // All 0: no smoothness; node 0 names node 2 (0) and node 1 names node 0 (0): none pays.
        const EnergyTerms e = energy(p, {0, 0, 0});
        EXPECT_NEAR(e.data, 1.3, 1e-12);
        EXPECT_EQ(e.smoothness, 0.0);
        EXPECT_EQ(e.consistency, 0.0);
    }
    // Without partners (or with a zero weight) there is no consistency term.
    p.consistency = 0;
    EXPECT_EQ(energy(p, {0, 1, 1}).consistency, 0.0);
    p.partner.clear();
    p.consistency = 2.0;
    EXPECT_EQ(energy(p, {0, 1, 1}).consistency, 0.0);
}

TEST(MeanShift, FindsPlantedModesOrderedBySupport) {
    std::mt19937 rng(3);
    std::normal_distribution<double> g(0.0, 0.2);
    std::uniform_real_distribution<double> clutter(-8.0, 8.0);
    Vector6d centres[3];
    centres[0] << 0, 0, 0, 0, 0, 0;
    centres[1] << 4, -1, 2, 0, 3, 1;
    centres[2] << -3, 3, -2, 2, -1, 4;
    const int sizes[3] = {150, 400, 250};  // deliberately not in order
    std::vector<Vector6d> points;
    for (int c = 0; c < 3; ++c)
        for (int k = 0; k < sizes[c]; ++k) {
            Vector6d x;
            for (int d = 0; d < 6; ++d) x[d] = centres[c][d] + g(rng);
            points.push_back(x);
        }
    for (int k = 0; k < 200; ++k) {
        Vector6d x;
        for (int d = 0; d < 6; ++d) x[d] = clutter(rng);
        points.push_back(x);
    }
    std::shuffle(points.begin(), points.end(), rng);
    const std::vector<Mode> modes = mean_shift(points);
    ASSERT_GE(modes.size(), 3u);
    // Strongest first: the 400, the 250, the 150.
    const int order[3] = {1, 2, 0};
    for (int k = 0; k < 3; ++k) {
        const int c = order[k];
        EXPECT_LT((modes[size_t(k)].centre - centres[c]).norm(), 0.1) << "mode " << k;
        // Its cluster's points, and perhaps a few of the clutter's near it.
        EXPECT_GE(modes[size_t(k)].support, 0.95 * sizes[c]) << "mode " << k;
        EXPECT_LE(modes[size_t(k)].support, sizes[c] + 20) << "mode " << k;
    }
    EXPECT_GT(modes[0].support, modes[1].support);
    EXPECT_GT(modes[1].support, modes[2].support);
    // Whatever else it found is clutter: far weaker.
    for (size_t k = 3; k < modes.size(); ++k) EXPECT_LT(modes[k].support, 20) << "mode " << k;
    // Supports account for every point.
    double total = 0;
    for (const auto& m : modes) total += m.support;
    EXPECT_NEAR(total, double(points.size()), 1e-9);
    EXPECT_TRUE(mean_shift({}).empty());
}

TEST(MeanShift, SubsampledSeedsScaleTheSupport) {
    // More points than seeds: each converged seed stands for points / seeds of them.
    std::mt19937 rng(5);
    std::normal_distribution<double> g(0.0, 0.2);
    std::vector<Vector6d> points;
    for (int c = 0; c < 2; ++c)
        for (int k = 0; k < (c ? 600 : 1400); ++k) {
            Vector6d x = Vector6d::Constant(5.0 * c);
            for (int d = 0; d < 6; ++d) x[d] += g(rng);
            points.push_back(x);
        }
    MeanShiftConfig config;
    config.max_seeds = 500;
    const std::vector<Mode> modes = mean_shift(points, config);
    ASSERT_EQ(modes.size(), 2u);
    EXPECT_LT(modes[0].centre.norm(), 0.1);
    EXPECT_LT((modes[1].centre - Vector6d::Constant(5.0)).norm(), 0.1);
    EXPECT_NEAR(modes[0].support + modes[1].support, 2000.0, 1e-9);
    // 500 seeds drawn from 2000 points: about 350 of the first cluster's, each worth 4.
    EXPECT_NEAR(modes[0].support, 1400.0, 150.0);
}

TEST(MotionSpace, EncodeDecodeRoundTrip) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    MotionSpace space;
    space.centroid = Eigen::Vector3d(0.3, -0.2, 1.5);
    space.lever = 0.25;
    space.bandwidth = 0.02;
    for (int k = 0; k < 20; ++k) {
        const Eigen::Vector3d axis = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
        const double angle = 3.0 * std::abs(u(rng));  // up to ~172 degrees
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = Eigen::AngleAxisd(angle, axis).matrix();
        T.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
        const Vector6d v = space.encode(T);
        // The rotation half is rho omega / h, the translation half where the centroid goes.
        EXPECT_NEAR(v.head<3>().norm(), space.lever * angle / space.bandwidth, 1e-9);
        EXPECT_LT((v.tail<3>() * space.bandwidth - (T * space.centroid - space.centroid)).norm(),
                  1e-12);
        const Eigen::Isometry3d back = space.decode(v);
        EXPECT_LT((back.linear() - T.linear()).norm(), 1e-9) << k;
        EXPECT_LT((back.translation() - T.translation()).norm(), 1e-9) << k;
    }
    // A rotation about the centroid leaves it in place: a zero translation half.
    Eigen::Isometry3d R = Eigen::Isometry3d::Identity();
    R.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitY()).matrix();
    R.translation() = space.centroid - R.linear() * space.centroid;
    EXPECT_LT(space.encode(R).tail<3>().norm(), 1e-12);
    EXPECT_LT(space.encode(Eigen::Isometry3d::Identity()).norm(), 1e-12);
}

}  // namespace
}  // namespace vscan::articulate
