#include "trackers/articulate/labelling.hpp"

#include <algorithm>
#include <limits>
#include <stdexcept>

#include <maxflow/graph.h>

namespace vscan::articulate {

namespace {

using Graph = maxflow::Graph<double, double, double>;

bool active(const LabellingProblem& p, int l) { return p.active.empty() || p.active[size_t(l)]; }

/// Builds the move's binary energy: x_i = 0 keeps labels[i], x_i = 1 takes alpha. Unary costs
/// in e0/e1, pairwise tables (A = E00, B = E01, C = E10, D = E11) through `pair`.
template <class Pair>
void move_energy(const LabellingProblem& p, int alpha, const std::vector<int>& labels,
                 std::vector<double>& e0, std::vector<double>& e1, Pair&& pair) {
    const int L = p.labels;
    e0.assign(size_t(p.nodes), 0);
    e1.assign(size_t(p.nodes), 0);
    for (int i = 0; i < p.nodes; ++i) {
        e0[size_t(i)] = p.data[size_t(i) * size_t(L) + size_t(labels[size_t(i)])];
        e1[size_t(i)] = p.data[size_t(i) * size_t(L) + size_t(alpha)];
    }
    for (size_t e = 0; e < p.edges.size(); ++e) {
        const int a = p.edges[e].a, b = p.edges[e].b;
        const int la = labels[size_t(a)], lb = labels[size_t(b)];
        pair(a, b, p.pairwise(int(e), la, lb), p.pairwise(int(e), la, alpha),
             p.pairwise(int(e), alpha, lb), p.pairwise(int(e), alpha, alpha));
    }
    if (p.partner.empty() || p.consistency <= 0) return;
    const double w = p.consistency;
    for (int i = 0; i < p.nodes; ++i) {
        const int beta = labels[size_t(i)];
        const int p1 = p.partner[size_t(i) * size_t(L) + size_t(alpha)];
        if (beta == alpha) {
            // i is alpha either way: its partner pays unless it is (or becomes) alpha.
            if (p1 >= 0 && labels[size_t(p1)] != alpha) e0[size_t(p1)] += w;
            continue;
        }
        const int p0 = p.partner[size_t(i) * size_t(L) + size_t(beta)];
        if (p0 >= 0) {  // i keeps beta: cost unless its partner keeps beta too
            if (labels[size_t(p0)] == beta)
                pair(i, p0, 0.0, w, 0.0, 0.0);  // only (keep, take alpha) pays
            else
                e0[size_t(i)] += w;  // the partner is not beta and cannot become it
        }
        if (p1 >= 0 && labels[size_t(p1)] != alpha)
            pair(i, p1, 0.0, 0.0, w, 0.0);  // i takes alpha, its partner keeps another label
    }
}

}  // namespace

EnergyTerms energy(const LabellingProblem& p, const std::vector<int>& labels) {
    EnergyTerms E;
    const int L = p.labels;
    for (int i = 0; i < p.nodes; ++i)
        E.data += p.data[size_t(i) * size_t(L) + size_t(labels[size_t(i)])];
    for (size_t e = 0; e < p.edges.size(); ++e)
        E.smoothness +=
            p.pairwise(int(e), labels[size_t(p.edges[e].a)], labels[size_t(p.edges[e].b)]);
    if (!p.partner.empty() && p.consistency > 0)
        for (int i = 0; i < p.nodes; ++i) {
            const int q = p.partner[size_t(i) * size_t(L) + size_t(labels[size_t(i)])];
            if (q >= 0 && labels[size_t(q)] != labels[size_t(i)]) E.consistency += p.consistency;
        }
    return E;
}

bool expansion_move(const LabellingProblem& p, int alpha, std::vector<int>& labels) {
    std::vector<double> e0, e1;
    Graph g(p.nodes, int(p.edges.size()) * 2 + p.nodes);
    g.add_node(p.nodes);
    double constant = 0;
    auto pair = [&](int i, int j, double A, double B, double C, double D) {
        // Submodular: A + D <= B + C; otherwise lower A (truncation).
        if (A + D > B + C) A = B + C - D;
        // E = A + (C - A) x_i + (D - C) x_j + (B + C - A - D) (1 - x_i) x_j
        constant += A;
        e1[size_t(i)] += C - A;
        e1[size_t(j)] += D - C;
        const double k = B + C - A - D;
        if (k > 0) g.add_edge(i, j, k, 0);  // cut when i keeps (source) and j takes (sink)
    };
    move_energy(p, alpha, labels, e0, e1, pair);
    for (int i = 0; i < p.nodes; ++i) {
        // x_i = 1 is the sink side: cutting source->i costs e1, i->sink costs e0.
        const double m = std::min(e0[size_t(i)], e1[size_t(i)]);
        constant += m;
        g.add_tweights(i, e1[size_t(i)] - m, e0[size_t(i)] - m);
    }
    g.maxflow();
    std::vector<int> next = labels;
    bool changed = false;
    for (int i = 0; i < p.nodes; ++i)
        if (g.what_segment(i) == Graph::SINK && next[size_t(i)] != alpha) {
            next[size_t(i)] = alpha;
            changed = true;
        }
    if (!changed) return false;
    if (energy(p, next).total() < energy(p, labels).total() - 1e-12) {
        labels.swap(next);
        return true;
    }
    return false;
}

std::vector<int> brute_force_move(const LabellingProblem& p, int alpha,
                                  const std::vector<int>& labels) {
    if (p.nodes > 20) throw std::invalid_argument("brute_force_move: more than 20 nodes");
    struct Table {
        int i, j;
        double A, B, C, D;
    };
    std::vector<double> e0, e1;
    std::vector<Table> tables;
    move_energy(p, alpha, labels, e0, e1,
                [&](int i, int j, double A, double B, double C, double D) {
                    if (A + D > B + C) A = B + C - D;  // the same submodular move energy
                    tables.push_back({i, j, A, B, C, D});
                });
    double best = 1e300;
    unsigned arg = 0;
    for (unsigned x = 0; x < (1u << p.nodes); ++x) {
        double E = 0;
        for (int i = 0; i < p.nodes; ++i) E += (x >> i) & 1 ? e1[size_t(i)] : e0[size_t(i)];
        for (const auto& t : tables) {
            const bool xi = (x >> t.i) & 1, xj = (x >> t.j) & 1;
            E += xi ? (xj ? t.D : t.C) : (xj ? t.B : t.A);
        }
        if (E < best - 1e-12) best = E, arg = x;
    }
    std::vector<int> out = labels;
    for (int i = 0; i < p.nodes; ++i)
        if ((arg >> i) & 1) out[size_t(i)] = alpha;
    return out;
}

ExpansionReport alpha_expansion(const LabellingProblem& p, std::vector<int>& labels,
                                int max_cycles) {
    if (int(labels.size()) != p.nodes)
        throw std::invalid_argument("alpha_expansion: one label per node expected");
    ExpansionReport r;
    r.initial = energy(p, labels);
    for (int c = 0; c < max_cycles; ++c) {
        ++r.cycles;
        int moves = 0;
        for (int alpha = 0; alpha < p.labels; ++alpha)
            if (active(p, alpha) && expansion_move(p, alpha, labels)) ++moves;
        r.moves += moves;
        if (moves == 0) break;
    }
    r.final = energy(p, labels);
    return r;
}

std::vector<int> tree_move(const LabellingProblem& p, const std::vector<int>& labels,
                           const std::vector<int>& group, const std::vector<int>& parent,
                           const std::vector<int>& candidates) {
    const size_t G = parent.size(), K = candidates.size(), L = size_t(p.labels);
    if (int(labels.size()) != p.nodes || int(group.size()) != p.nodes)
        throw std::invalid_argument("tree_move: one label and one group per node expected");
    for (size_t g = 0; g < G; ++g)
        if (g == 0 ? parent[g] != -1 : (parent[g] < 0 || size_t(parent[g]) >= g))
            throw std::invalid_argument("tree_move: parent[0] = -1 and parent[g] in [0, g)");
    for (int g : group)
        if (g < -1 || g >= int(G)) throw std::invalid_argument("tree_move: group out of range");
    for (int c : candidates)
        if (c < 0 || c >= p.labels) throw std::invalid_argument("tree_move: label out of range");
    std::vector<int> out = labels;
    if (G == 0 || K == 0) return out;
    // sub[g][k]: the least cost of g's subtree with g labelled candidates[k].
    std::vector<std::vector<double>> sub(G, std::vector<double>(K, 0.0));
    std::vector<std::vector<size_t>> to_parent(G);  // edges between g and its parent
    for (int i = 0; i < p.nodes; ++i) {
        const int g = group[size_t(i)];
        if (g < 0) continue;
        for (size_t k = 0; k < K; ++k)
            sub[size_t(g)][k] += p.data[size_t(i) * L + size_t(candidates[k])];
    }
    for (size_t e = 0; e < p.edges.size(); ++e) {
        const int a = p.edges[e].a, b = p.edges[e].b;
        const int ga = group[size_t(a)], gb = group[size_t(b)];
        if (ga < 0 && gb < 0) continue;
        if (ga >= 0 && gb >= 0) {
            if (ga == gb) continue;  // one label inside a group: V(l, l) = 0
            if (parent[size_t(ga)] == gb) to_parent[size_t(ga)].push_back(e);
            if (parent[size_t(gb)] == ga) to_parent[size_t(gb)].push_back(e);
            continue;
        }
        const size_t g = size_t(ga >= 0 ? ga : gb);
        for (size_t k = 0; k < K; ++k)
            sub[g][k] += ga >= 0 ? p.pairwise(int(e), candidates[k], labels[size_t(b)])
                                 : p.pairwise(int(e), labels[size_t(a)], candidates[k]);
    }
    std::vector<std::vector<size_t>> choice(G, std::vector<size_t>(K, 0));
    for (size_t g = G; g-- > 1;) {
        const size_t up = size_t(parent[g]);
        for (size_t kp = 0; kp < K; ++kp) {
            double best = std::numeric_limits<double>::infinity();
            size_t arg = 0;
            for (size_t k = 0; k < K; ++k) {
                double c = sub[g][k];
                for (size_t e : to_parent[g]) {
                    const bool a_in_g = group[size_t(p.edges[e].a)] == int(g);
                    c += a_in_g ? p.pairwise(int(e), candidates[k], candidates[kp])
                                : p.pairwise(int(e), candidates[kp], candidates[k]);
                }
                if (c < best) best = c, arg = k;
            }
            sub[up][kp] += best;
            choice[g][kp] = arg;
        }
    }
    std::vector<size_t> pick(G, 0);
    for (size_t k = 1; k < K; ++k)
        if (sub[0][k] < sub[0][pick[0]]) pick[0] = k;
    for (size_t g = 1; g < G; ++g) pick[g] = choice[g][pick[size_t(parent[g])]];
    for (int i = 0; i < p.nodes; ++i)
        if (group[size_t(i)] >= 0) out[size_t(i)] = candidates[pick[size_t(group[size_t(i)])]];
    return out;
}

}  // namespace vscan::articulate
