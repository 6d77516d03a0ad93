#pragma once
/// @brief Multi-label energy minimisation by alpha-expansion (Boykov, Veksler, Zabih, "Fast
/// Approximate Energy Minimization via Graph Cuts", PAMI 2001), each expansion move a min cut
/// computed by the Boykov-Kolmogorov max-flow of Debian's libmaxflow.
///
///   E(l) = sum_i D_i(l_i) + sum_(i,j) V_ij(l_i, l_j) + w_c sum_i [ l_p != l_i ],  p = P(i, l_i)
///
/// D: data costs (a table nodes x labels); V: pairwise costs on edges (a callback, V(l, l) = 0
/// expected); the last sum is the consistency term of symmetric labelling: node i with label l
/// names a partner node P(i, l) (or none) that should carry the same label (the point of the
/// other shape that motion l moves i onto). An expansion move lets every node keep its label or
/// take alpha; the move's energy is a binary function whose pairwise tables are made
/// submodular where they are not (the keep-keep cost lowered to the largest value allowed,
/// Rother et al. 2005's truncation), so a move is accepted only if the true energy falls.
#include <functional>
#include <vector>

namespace vscan::articulate {

struct LabellingProblem {
    int nodes = 0, labels = 0;
    std::vector<double> data;  ///< nodes x labels, row-major: data[i * labels + l]
    struct Edge {
        int a, b;
    };
    std::vector<Edge> edges;
    /// V(edge index, label of a, label of b) >= 0.
    std::function<double(int, int, int)> pairwise;
    /// nodes x labels, -1 where none; empty: no consistency term.
    std::vector<int> partner;
    double consistency = 0;  ///< w_c
    /// Labels that may be used (empty: all); others are never expanded into.
    std::vector<char> active;
};

struct EnergyTerms {
    double data = 0, smoothness = 0, consistency = 0;
    [[nodiscard]] double total() const { return data + smoothness + consistency; }
};

[[nodiscard]] EnergyTerms energy(const LabellingProblem& problem, const std::vector<int>& labels);

/// @brief One expansion move on alpha: the labelling of least move energy among those where
/// every node keeps its label or takes alpha. Applied to `labels` only if it lowers the true
/// energy; returns whether it did.
bool expansion_move(const LabellingProblem& problem, int alpha, std::vector<int>& labels);

/// @brief The minimum of the move energy over all 2^nodes moves, by enumeration (tests; at
/// most 20 nodes): the labelling it gives.
[[nodiscard]] std::vector<int> brute_force_move(const LabellingProblem& problem, int alpha,
                                                const std::vector<int>& labels);

/// @brief A block move over a tree of groups of nodes (the parts of a limb): every group takes
/// one label of `candidates` at once, the choice of least energy over the data of the groups'
/// nodes and the pairwise terms of the edges that touch a group, the other nodes' labels held.
/// `group`: per node its group (-1: not moved); `parent`: per group its parent, -1 for group 0
/// and in [0, g) for group g. Edges between two groups count where the groups are parent and
/// child, and are left out otherwise; the consistency term is left out. Exact, by dynamic
/// programming from the leaves (groups x candidates^2 pairwise evaluations per tree edge).
/// Returns `labels` with the groups' nodes relabelled. Throws std::invalid_argument on a
/// malformed tree or sizes.
[[nodiscard]] std::vector<int> tree_move(const LabellingProblem& problem,
                                         const std::vector<int>& labels,
                                         const std::vector<int>& group,
                                         const std::vector<int>& parent,
                                         const std::vector<int>& candidates);

struct ExpansionReport {
    int cycles = 0, moves = 0;  ///< cycles over the labels, moves that lowered the energy
    EnergyTerms initial, final;
};

/// @brief Cycles of expansion moves over the active labels until a cycle lowers nothing (or
/// max_cycles). `labels` is the initial labelling (every entry in [0, labels)) and the result.
ExpansionReport alpha_expansion(const LabellingProblem& problem, std::vector<int>& labels,
                                int max_cycles = 8);

}  // namespace vscan::articulate
