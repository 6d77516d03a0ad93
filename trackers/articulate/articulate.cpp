#include "trackers/articulate/articulate.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <numeric>
#include <stdexcept>

#include <tbb/parallel_for.h>

#include "icp/correspondence.hpp"
#include "icp/linear_system.hpp"
#include "icp/rigid_model.hpp"
#include "icp/terms.hpp"
#include "trackers/articulate/piecewise_rigid.hpp"

namespace vscan::articulate {

namespace {

using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
    return std::chrono::duration<double>(Clock::now() - t).count();
}

icp::PointCloud sample_cloud(const Shape& s) {
    icp::PointCloud c;
    for (int i : s.samples) {
        c.points.push_back(s.cloud.points[size_t(i)]);
        c.normals.push_back(s.cloud.normals[size_t(i)]);
    }
    return c;
}

/// Unique k-nearest-neighbour edges (i < j) among a shape's samples, no longer than `max_len`.
std::vector<LabellingProblem::Edge> sample_edges(const icp::KdTreeSearch& samples, int k,
                                                 double max_len, int offset) {
    std::vector<LabellingProblem::Edge> edges;
    const auto& pts = samples.cloud().points;
    std::vector<unsigned> idx(size_t(k) + 1);
    std::vector<float> d2(size_t(k) + 1);
    for (size_t i = 0; i < pts.size(); ++i) {
        const size_t n = samples.knn(pts[i], size_t(k) + 1, idx.data(), d2.data());
        for (size_t r = 0; r < n; ++r) {
            const unsigned j = idx[r];
            if (j == i || double(d2[r]) > max_len * max_len) continue;
            edges.push_back(
                {int(std::min<size_t>(i, j)) + offset, int(std::max<size_t>(i, j)) + offset});
        }
    }
    std::sort(edges.begin(), edges.end(),
              [](const auto& x, const auto& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });
    edges.erase(std::unique(edges.begin(), edges.end(),
                            [](const auto& x, const auto& y) { return x.a == y.a && x.b == y.b; }),
                edges.end());
    return edges;
}

}  // namespace

ArticulateResult register_articulated(const icp::PointCloud& source_cloud,
                                      const icp::PointCloud& target_cloud,
                                      const ArticulateConfig& config, const Progress& progress) {
    const auto t_start = Clock::now();
    const int stages = config.refine ? 5 : 4;
    const auto report = [&](const std::string& s, int k) {
        if (progress) progress(s, k, stages);
    };
    ArticulateResult R;

    // 1. Features.
    auto t = Clock::now();
    report("features", 1);
    if (config.max_labels < 1 || config.neighbours < 1 || config.patch_starts < 0 ||
        config.features.samples < 3)
        throw std::invalid_argument(
            "articulated registration needs max_labels >= 1, neighbours >= 1, patch_starts >= 0 "
            "and samples >= 3");
    if (!icp::normals_usable(source_cloud) || !icp::normals_usable(target_cloud))
        throw std::invalid_argument(
            "both shapes need one unit normal per point (shape_points gives them)");
    const double D = icp::bounding_diagonal(source_cloud);
    if (!(D > 0)) throw std::runtime_error("the source has no extent");
    if (!(icp::bounding_diagonal(target_cloud) > 0))
        throw std::runtime_error("the target has no extent");
    const Shape S = build_shape(source_cloud, config.features, D);
    const Shape T = build_shape(target_cloud, config.features, D);
    const size_t ns = S.samples.size(), nt = T.samples.size();
    // The sample spacing, floored (coincident samples of a triangle soup give 0): the
    // refinement's step test and the seams' lengths are in its units.
    const double spacing = std::max(S.spacing, 1e-3 * D);
    R.source_samples = ns;
    R.target_samples = nt;
    R.seconds.features = since(t);

    // 2. Motions, both ways.
    t = Clock::now();
    report("motions", 2);
    std::vector<Eigen::Isometry3d> motions = sample_motions(
        S, T, match_features(S, T, config.sampling.matches_per_point), config.sampling);
    for (const auto& M : sample_motions(
             T, S, match_features(T, S, config.sampling.matches_per_point), config.sampling))
        motions.push_back(M.inverse());
    R.motions = motions.size();
    if (motions.empty())
        throw std::runtime_error(
            "no motion could be sampled: no sample has a distinct local frame (flat or "
            "featureless shapes)");
    R.seconds.motions = since(t);

    // 3. Clustering.
    t = Clock::now();
    report("clustering", 3);
    MotionSpace space;
    for (const auto& p : source_cloud.points) space.centroid += p.cast<double>();
    space.centroid /= double(source_cloud.size());
    space.lever = config.lever * D;
    space.bandwidth = config.bandwidth * D;
    std::vector<Vector6d> encoded(motions.size());
    for (size_t i = 0; i < motions.size(); ++i) encoded[i] = space.encode(motions[i]);
    const std::vector<Mode> modes = mean_shift(encoded, config.mean_shift);
    R.modes = modes.size();
    int L = std::min<int>(config.max_labels, int(modes.size()));
    std::vector<Eigen::Isometry3d> label_motion(static_cast<size_t>(L)),
        label_inverse(static_cast<size_t>(L));
    for (int l = 0; l < L; ++l) {
        label_motion[size_t(l)] = space.decode(modes[size_t(l)].centre);
        label_inverse[size_t(l)] = label_motion[size_t(l)].inverse();
    }
    R.seconds.clustering = since(t);

    // 4. Labelling of both shapes' samples: nodes [0, ns) source, [ns, ns + nt) target.
    t = Clock::now();
    report("labelling", 4);
    const double tau = config.truncation * D;
    const float tau2 = float(tau * tau);
    const double cos_max = std::cos(config.max_normal_angle_deg * M_PI / 180.0);
    const icp::KdTreeSearch source_samples(sample_cloud(S)), target_samples(sample_cloud(T));
    LabellingProblem P;
    P.nodes = int(ns + nt);
    P.labels = L;
    P.data.assign(size_t(P.nodes) * size_t(L), 1.0);
    P.partner.assign(size_t(P.nodes) * size_t(L), -1);
    P.consistency = config.consistency;
    // Data cost of a point p with normal n moved by M onto `to` (and where it lands).
    const auto point_cost = [&](const icp::KdTreeSearch& to, const Eigen::Vector3d& p,
                                const Eigen::Vector3d& n, const Eigen::Isometry3d& M,
                                Eigen::Vector3f& y) {
        y = (M * p).cast<float>();
        icp::Match hit;
        if (!to.find(y, tau2, hit)) return 1.0;
        const double c =
            hit.normal.allFinite() ? (M.linear() * n).dot(hit.normal.cast<double>()) : 1.0;
        if (c < cos_max) return 1.0;
        return std::min(1.0, double(hit.distance_sq) / (tau * tau) +
                                 config.normal_cost * std::max(0.0, 1.0 - c) / (1.0 - cos_max));
    };
    // The data term of the motion fits (patches, re-estimation, refinement): point-to-plane with
    // a little point-to-point, a Welsch kernel of the given scale, the gate tau.
    const auto data_config = [&](double kernel_scale) {
        icp::DataTermConfig data;
        data.plane_weight = 1.0;
        data.point_weight = 0.1;
        data.kernel = icp::RobustKernel{icp::KernelType::Welsch, float(kernel_scale)};
        data.max_distance = float(tau);
        data.max_normal_angle_deg = config.max_normal_angle_deg;
        return data;
    };
    // The rigid motion that lays source points (with normals) on the target: 10 iterations of
    // the core's solver from `start`.
    const auto fit_rigid = [&](const std::vector<Eigen::Vector3f>& pts,
                               const std::vector<Eigen::Vector3f>& nrm,
                               const Eigen::Isometry3d& start) {
        icp::RigidModel model(pts, start, spacing, &nrm);
        icp::PointToTargetTerm term(*T.tree, data_config(0.25 * tau));
        icp::SolverConfig sc;
        sc.max_iterations = 10;
        sc.min_residuals = 6;
        (void)icp::minimise(model, {&term}, sc);
        return model.transform();
    };
    // Where each node lands under each label's motion (nodes x labels, as P.data).
    std::vector<Eigen::Vector3f> moved;
    // Data costs and partners of the samples of `from` under every label's motion M.
    const auto fill = [&](const Shape& from, const icp::KdTreeSearch& to_dense,
                          const icp::KdTreeSearch& to_samples, int offset, int partner_offset,
                          const std::vector<Eigen::Isometry3d>& M, int first_label = 0) {
        tbb::parallel_for(size_t(0), from.samples.size(), [&](size_t i) {
            const Eigen::Vector3d p = from.point(int(i)), n = from.normal(int(i));
            for (int l = first_label; l < L; ++l) {
                Eigen::Vector3f y;
                const double cost = point_cost(to_dense, p, n, M[size_t(l)], y);
                const size_t k = (size_t(offset) + i) * size_t(L) + size_t(l);
                P.data[k] = cost;
                moved[k] = y;
                P.partner[k] = -1;
                icp::Match near;
                if (cost < 1.0 && to_samples.find(y, tau2, near))
                    P.partner[k] = partner_offset + near.index;
            }
        });
    };
    moved.assign(size_t(P.nodes) * size_t(L), Eigen::Vector3f::Zero());
    fill(S, *T.tree, target_samples, 0, int(ns), label_motion);
    // Patch proposals: the modes are averages of noisy one-match motions and miss small parts
    // (a lower leg: a thin cylinder's frames slide along it). Patches of source samples around
    // evenly spread seeds are each fitted by ICP from the labels that fit them best, and the
    // fitted motion is a new label where no label is within one bandwidth of it.
    const auto propose = [&](const std::vector<int>* current) {
        std::vector<int> seeds;
        {
            std::vector<Eigen::Vector3f> pts;
            for (size_t i = 0; i < ns; ++i) pts.push_back(S.point(int(i)).cast<float>());
            seeds = farthest_point_samples(pts, config.patches);
        }
        std::vector<Eigen::Isometry3d> found(seeds.size());
        std::vector<double> found_cost(seeds.size(), 2.0);
        tbb::parallel_for(size_t(0), seeds.size(), [&](size_t k) {
            std::vector<unsigned> patch;
            source_samples.within(S.point(seeds[k]).cast<float>(), float(config.patch_radius * D),
                                  patch);
            if (patch.size() < 8) return;
            std::vector<std::pair<double, int>> fit(static_cast<size_t>(L));
            for (int l = 0; l < L; ++l) {
                double sum = 0;
                for (unsigned i : patch) sum += P.data[size_t(i) * size_t(L) + size_t(l)];
                fit[size_t(l)] = {sum, l};
            }
            const int starts = std::min(config.patch_starts, L);
            std::partial_sort(fit.begin(), fit.begin() + starts, fit.end());
            std::vector<int> start;
            for (int r = 0; r < starts; ++r) start.push_back(fit[size_t(r)].second);
            if (current) {
                // After a labelling, also the motions of the parts around the patch (a lower
                // leg from its thigh's motion).
                std::vector<unsigned> around;
                source_samples.within(S.point(seeds[k]).cast<float>(),
                                      float(2 * config.patch_radius * D), around);
                for (unsigned i : around) {
                    const int l = (*current)[i];
                    if (std::find(start.begin(), start.end(), l) == start.end() &&
                        int(start.size()) < 2 * config.patch_starts)
                        start.push_back(l);
                }
            }
            std::vector<Eigen::Vector3f> pts, nrm;
            for (unsigned i : patch) {
                pts.push_back(S.point(int(i)).cast<float>());
                nrm.push_back(S.normal(int(i)).cast<float>());
            }
            for (int l : start) {
                const Eigen::Isometry3d fitted = fit_rigid(pts, nrm, label_motion[size_t(l)]);
                double cost = 0;
                for (unsigned i : patch) {
                    Eigen::Vector3f y;
                    cost += point_cost(*T.tree, S.point(int(i)), S.normal(int(i)), fitted, y);
                }
                cost /= double(patch.size());
                if (cost < found_cost[k]) found_cost[k] = cost, found[k] = fitted;
            }
        });
        std::vector<size_t> order(seeds.size());
        std::iota(order.begin(), order.end(), size_t(0));
        std::stable_sort(order.begin(), order.end(),
                         [&](size_t a, size_t b) { return found_cost[a] < found_cost[b]; });
        std::vector<Vector6d> known;
        for (const auto& M : label_motion) known.push_back(space.encode(M));
        for (size_t k : order) {
            if (found_cost[k] > config.patch_max_cost) break;
            const Vector6d v = space.encode(found[k]);
            bool fresh = true;
            for (const auto& u : known) fresh = fresh && (u - v).norm() > 1.0;
            if (!fresh) continue;
            known.push_back(v);
            label_motion.push_back(found[k]);
            label_inverse.push_back(found[k].inverse());
            ++R.proposals;
        }
        L = int(label_motion.size());
        P.labels = L;
        P.data.assign(size_t(P.nodes) * size_t(L), 1.0);
        P.partner.assign(size_t(P.nodes) * size_t(L), -1);
        moved.assign(size_t(P.nodes) * size_t(L), Eigen::Vector3f::Zero());
        fill(S, *T.tree, target_samples, 0, int(ns), label_motion);
    };
    if (config.patches > 0) propose(nullptr);
    fill(T, *S.tree, source_samples, int(ns), 0, label_inverse);
    const double max_len = 3.0 * std::max({S.spacing, T.spacing, spacing});
    P.edges = sample_edges(source_samples, config.neighbours, max_len, 0);
    const size_t source_edges = P.edges.size();
    for (const auto& e : sample_edges(target_samples, config.neighbours, max_len, int(ns)))
        P.edges.push_back(e);
    std::vector<Eigen::Vector3d> node_point(size_t(P.nodes));
    for (size_t i = 0; i < ns; ++i) node_point[i] = S.point(int(i));
    for (size_t j = 0; j < nt; ++j) node_point[ns + j] = T.point(int(j));
    std::vector<float> edge_length(P.edges.size());
    for (size_t e = 0; e < P.edges.size(); ++e)
        edge_length[e] =
            float((node_point[size_t(P.edges[e].a)] - node_point[size_t(P.edges[e].b)]).norm());
    P.pairwise = [&](int e, int a, int b) -> double {
        if (a == b) return 0.0;
        const auto& E = P.edges[size_t(e)];
        const Eigen::Vector3f& ya = moved[size_t(E.a) * size_t(L) + size_t(a)];
        const Eigen::Vector3f& yb = moved[size_t(E.b) * size_t(L) + size_t(b)];
        const double stretch = std::abs(double((ya - yb).norm() - edge_length[size_t(e)]));
        return config.smoothness *
               std::min(config.smoothness_cap, config.potts + stretch / spacing);
    };
    std::vector<int> labels(size_t(P.nodes));
    const auto best_label = [&](int i) {
        int arg = -1;
        double best = 0;
        for (int l = 0; l < L; ++l) {
            if (!P.active.empty() && !P.active[size_t(l)]) continue;
            const double c = P.data[size_t(i) * size_t(L) + size_t(l)];
            if (arg < 0 || c < best) best = c, arg = l;
        }
        return arg;
    };
    // Only labels that could make a part are expanded: those that lay at least the smallest
    // part's worth of source samples well (cost < 1/2) on the target, and those in use.
    const int min_count = std::max(3, int(std::ceil(config.min_part * double(ns))));
    const auto plausible = [&](const std::vector<int>* current) {
        P.active.assign(size_t(L), 0);
        for (int l = 0; l < L; ++l) {
            int good = 0;
            for (size_t i = 0; i < ns && good < min_count; ++i)
                good += P.data[i * size_t(L) + size_t(l)] < 0.5;
            P.active[size_t(l)] = good >= min_count;
        }
        if (current)
            for (int l : *current) P.active[size_t(l)] = 1;
        if (std::none_of(P.active.begin(), P.active.end(), [](char c) { return c != 0; }))
            P.active.clear();  // nothing fits well: let every label compete
    };
    plausible(nullptr);
    for (int i = 0; i < P.nodes; ++i) labels[size_t(i)] = best_label(i);
    R.initial_energy = energy(P, labels);
    R.expansion = alpha_expansion(P, labels, config.max_cycles);
    // Later expansions start from the current labelling and add to the report.
    const auto expand_again = [&]() {
        const ExpansionReport more = alpha_expansion(P, labels, config.max_cycles);
        R.expansion.cycles += more.cycles;
        R.expansion.moves += more.moves;
    };
    // Re-estimate each used label's motion from the samples it holds (point-to-plane ICP of
    // the source samples onto the target), recompute the costs and expand again: the modes
    // are averages of noisy frame motions, and a leg's precise motion is what tells it from a
    // symmetric neighbour's (Isack & Boykov's PEARL: propose, expand, re-estimate).
    for (int round = 0; round < config.refits; ++round) {
        std::vector<std::vector<size_t>> members(static_cast<size_t>(L));
        for (size_t i = 0; i < ns; ++i) members[size_t(labels[i])].push_back(i);
        tbb::parallel_for(0, L, [&](int l) {
            const auto& m = members[size_t(l)];
            if (m.size() < 6) return;
            std::vector<Eigen::Vector3f> pts, nrm;
            for (size_t i : m) {
                pts.push_back(S.point(int(i)).cast<float>());
                nrm.push_back(S.normal(int(i)).cast<float>());
            }
            label_motion[size_t(l)] = fit_rigid(pts, nrm, label_motion[size_t(l)]);
            label_inverse[size_t(l)] = label_motion[size_t(l)].inverse();
        });
        fill(S, *T.tree, target_samples, 0, int(ns), label_motion);
        fill(T, *S.tree, source_samples, int(ns), 0, label_inverse);
        plausible(&labels);
        expand_again();
    }
    // A second round of proposals from the labelling's own motions (a lower leg's patch now
    // starts from its thigh's motion), then expand again.
    if (config.patches > 0 && config.proposal_rounds > 1) {
        propose(&labels);
        fill(T, *S.tree, source_samples, int(ns), 0, label_inverse);
        plausible(&labels);
        expand_again();
    }
    R.candidates = label_motion;
    // Drop labels that cover too few source samples, re-expand with the rest.
    for (int round = 0; round < 4; ++round) {
        std::vector<int> count(size_t(L), 0);
        for (size_t i = 0; i < ns; ++i) ++count[size_t(labels[i])];
        std::vector<char> active(size_t(L), 0);
        bool dropped = false;
        for (int l = 0; l < L; ++l) {
            active[size_t(l)] = count[size_t(l)] >= min_count;
            const bool was = P.active.empty() || P.active[size_t(l)];
            dropped |= was && !active[size_t(l)];
        }
        if (!dropped) break;
        if (std::none_of(active.begin(), active.end(), [](char c) { return c != 0; }))
            throw std::runtime_error(
                "no motion explains enough of the source (every label "
                "covers fewer than " +
                std::to_string(min_count) + " samples)");
        P.active = active;
        for (int i = 0; i < P.nodes; ++i)
            if (!active[size_t(labels[size_t(i)])]) labels[size_t(i)] = best_label(i);
        expand_again();
    }
    // Limb moves. An expansion move changes one label at a time, so a limb laid on its
    // symmetric twin (a thigh and its lower leg, torn off the body at the hip, its own joints
    // intact) is a local minimum: moving the thigh alone tears the knee. A torn seam (mean
    // edge stretch above `tear_spacings` sample spacings) cuts the source's part graph; the
    // parts on its far side (the limb: a tree of parts joined by intact seams, rooted at the
    // part B at the seam, A the anchor on the near side) are relabelled together:
    //  - hinge candidates for B: A's motion after rotations about the seam's centre, the best
    //    few fitted by ICP on B's samples, added as labels;
    //  - every part of the limb takes one label, all labels candidates, by dynamic programming
    //    over the tree (exact for the source's data and seam costs, the target held fixed);
    //    the chosen motions are refitted on their parts' samples (new labels) and the tree
    //    solved again;
    //  - if that lowers the limb's source energy, the limb takes those labels, the target
    //    samples it lands on take them too, the target is relabelled by ICM and the labelling
    //    expanded again.
    // A move is kept even when the whole energy rose (putting one leg right can tear a seam
    // that the next move closes); the labelling of least energy seen is the result.
    // The target's labels given the source's (fixed): sweeps of iterated conditional modes
    // over the target nodes, each taking the active label of least data, smoothness and
    // consistency cost given its neighbours and the source samples that land on it.
    std::vector<std::vector<std::pair<int, size_t>>> target_adjacent(nt);  // (node, edge)
    for (size_t e = source_edges; e < P.edges.size(); ++e) {
        target_adjacent[size_t(P.edges[e].a) - ns].push_back({P.edges[e].b, e});
        target_adjacent[size_t(P.edges[e].b) - ns].push_back({P.edges[e].a, e});
    }
    const auto relabel_target = [&](std::vector<int>& lab) {
        std::vector<std::vector<int>> landing(nt);  // source labels landing on each target node
        for (size_t i = 0; i < ns; ++i) {
            const int j = P.partner[i * size_t(L) + size_t(lab[i])];
            if (j >= 0) landing[size_t(j) - ns].push_back(lab[i]);
        }
        for (int sweep = 0; sweep < 3; ++sweep)
            for (size_t j = 0; j < nt; ++j) {
                const size_t node = ns + j;
                double best_c = std::numeric_limits<double>::infinity();
                int best_l = lab[node];
                for (int l = 0; l < L; ++l) {
                    if (!P.active.empty() && !P.active[size_t(l)] && l != lab[node]) continue;
                    double c = P.data[node * size_t(L) + size_t(l)];
                    const int q = P.partner[node * size_t(L) + size_t(l)];
                    if (q >= 0 && lab[size_t(q)] != l) c += P.consistency;
                    for (int k : landing[j]) c += P.consistency * (k != l);
                    for (const auto& [o, e] : target_adjacent[j])
                        c += int(node) == P.edges[e].a ? P.pairwise(int(e), l, lab[size_t(o)])
                                                       : P.pairwise(int(e), lab[size_t(o)], l);
                    if (c < best_c) best_c = c, best_l = l;
                }
                lab[node] = best_l;
            }
    };
    std::vector<std::pair<int, int>> tried;  // (anchor, limb root) pairs of labels
    std::vector<int> best_labels = labels;
    std::vector<char> best_active = P.active;
    double best_energy = energy(P, labels).total();
    const auto refill = [&]() {  // the tables widened to labels added, their costs filled
        const int L0 = L;
        L = int(label_motion.size());
        if (L == L0) return;
        std::vector<double> data(size_t(P.nodes) * size_t(L), 1.0);
        std::vector<int> partner(size_t(P.nodes) * size_t(L), -1);
        std::vector<Eigen::Vector3f> at(size_t(P.nodes) * size_t(L), Eigen::Vector3f::Zero());
        for (size_t i = 0; i < size_t(P.nodes); ++i)
            for (size_t l = 0; l < size_t(L0); ++l) {
                data[i * size_t(L) + l] = P.data[i * size_t(L0) + l];
                partner[i * size_t(L) + l] = P.partner[i * size_t(L0) + l];
                at[i * size_t(L) + l] = moved[i * size_t(L0) + l];
            }
        P.labels = L;
        P.data = std::move(data);
        P.partner = std::move(partner);
        moved = std::move(at);
        fill(S, *T.tree, target_samples, 0, int(ns), label_motion, L0);
        fill(T, *S.tree, source_samples, int(ns), 0, label_inverse, L0);
    };
    for (int round = 0, tries = 0; round < config.limb_rounds && tries < config.limb_tries;
         ++round) {
        // Seams between the source's labels: edges and summed stretch.
        std::map<std::pair<int, int>, std::pair<int, double>> seams;
        for (size_t e = 0; e < source_edges; ++e) {
            const int a = P.edges[e].a, b = P.edges[e].b;
            const int la = labels[size_t(a)], lb = labels[size_t(b)];
            if (la == lb) continue;
            const double st = std::abs(double((moved[size_t(a) * size_t(L) + size_t(la)] -
                                               moved[size_t(b) * size_t(L) + size_t(lb)])
                                                  .norm() -
                                              edge_length[e]));
            auto& x = seams[{std::min(la, lb), std::max(la, lb)}];
            x.first += 1;
            x.second += st;
        }
        const auto torn = [&](const std::pair<int, double>& x) {
            return x.second / x.first > config.tear_spacings * spacing;
        };
        std::vector<std::pair<double, std::pair<int, int>>> candidates;  // (tear, seam)
        for (const auto& [ab, x] : seams)
            if (x.first >= 2 && torn(x)) candidates.push_back({-x.second, ab});
        std::sort(candidates.begin(), candidates.end());
        bool moved_limb = false;
        for (const auto& cand : candidates) {
            if (moved_limb || tries >= config.limb_tries) break;
            for (int side = 0; side < 2 && !moved_limb && tries < config.limb_tries; ++side) {
                const int A = side ? cand.second.second : cand.second.first;
                const int B = side ? cand.second.first : cand.second.second;
                if (std::find(tried.begin(), tried.end(), std::pair{A, B}) != tried.end()) continue;
                // The limb: labels reached from B over intact seams, not through A; a tree
                // (parent per label, in the order reached).
                std::vector<int> parent(size_t(L), -2), order = {B};
                parent[size_t(B)] = -1;
                bool closed = false;
                for (size_t q = 0; q < order.size(); ++q) {
                    const int x = order[q];
                    for (const auto& [ab, st] : seams) {
                        if (torn(st) || (ab.first != x && ab.second != x)) continue;
                        const int y = ab.first == x ? ab.second : ab.first;
                        if (y == A) closed = true;
                        if (y == A || parent[size_t(y)] != -2) continue;
                        parent[size_t(y)] = x;
                        order.push_back(y);
                    }
                }
                if (closed) continue;  // A and B are also joined by intact seams
                std::vector<size_t> limb;
                for (size_t i = 0; i < ns; ++i)
                    if (parent[size_t(labels[i])] != -2) limb.push_back(i);
                if (limb.size() < 6 || 2 * limb.size() > ns) continue;
                // Each part of the limb takes one label (all labels candidates: a limb's
                // right motion may have lost to its twin's everywhere), by the tree move over
                // the source samples (labelling.hpp); the target's nodes are held.
                const auto solve_dp = [&]() {
                    std::vector<int> group(size_t(P.nodes), -1), tree_parent(order.size(), -1);
                    const auto slot = [&](int label) {  // index of a part in `order`
                        return int(std::find(order.begin(), order.end(), label) - order.begin());
                    };
                    for (size_t i : limb) group[i] = slot(labels[i]);
                    for (size_t q = 1; q < order.size(); ++q)
                        tree_parent[q] = slot(parent[size_t(order[q])]);
                    std::vector<int> all(static_cast<size_t>(L));
                    std::iota(all.begin(), all.end(), 0);
                    return tree_move(P, labels, group, tree_parent, all);
                };
                if (config.hinge_starts > 0) {
                    // Hinge candidates for B: A's motion after a rotation about the seam's
                    // centre c (B stays attached to A), 13 axes x 10 angles scored on B's
                    // samples; the best few fitted by ICP on them are new labels.
                    Eigen::Vector3d c = Eigen::Vector3d::Zero();
                    int seam_n = 0;
                    for (size_t e = 0; e < source_edges; ++e) {
                        const int la = labels[size_t(P.edges[e].a)],
                                  lb = labels[size_t(P.edges[e].b)];
                        if ((la == A && lb == B) || (la == B && lb == A)) {
                            c += 0.5 * (node_point[size_t(P.edges[e].a)] +
                                        node_point[size_t(P.edges[e].b)]);
                            ++seam_n;
                        }
                    }
                    std::vector<Eigen::Vector3f> bp, bn;
                    for (size_t i : limb)
                        if (labels[i] == B) {
                            bp.push_back(S.point(int(i)).cast<float>());
                            bn.push_back(S.normal(int(i)).cast<float>());
                        }
                    if (seam_n > 0 && bp.size() >= 6) {
                        c /= double(seam_n);
                        std::vector<Eigen::Isometry3d> hinge;
                        for (int x = -1; x <= 1; ++x)
                            for (int y = -1; y <= 1; ++y)
                                for (int z = -1; z <= 1; ++z) {
                                    const Eigen::Vector3d axis(x, y, z);
                                    // one of each pair of opposite axes
                                    if (axis.isZero() || x < 0 ||
                                        (x == 0 && (y < 0 || (y == 0 && z < 0))))
                                        continue;
                                    for (double deg : {20., 40., 60., 90., 120.})
                                        for (double sgn : {-1., 1.}) {
                                            Eigen::Isometry3d H = Eigen::Isometry3d::Identity();
                                            H.linear() = Eigen::AngleAxisd(sgn * deg * M_PI / 180,
                                                                           axis.normalized())
                                                             .toRotationMatrix();
                                            H.translation() = c - H.linear() * c;
                                            hinge.push_back(label_motion[size_t(A)] * H);
                                        }
                                }
                        hinge.push_back(label_motion[size_t(A)]);
                        std::vector<std::pair<double, size_t>> hc(hinge.size());
                        tbb::parallel_for(size_t(0), hinge.size(), [&](size_t k) {
                            double cost = 0;
                            for (size_t j = 0; j < bp.size(); ++j) {
                                Eigen::Vector3f y;
                                cost += point_cost(*T.tree, bp[j].cast<double>(),
                                                   bn[j].cast<double>(), hinge[k], y);
                            }
                            hc[k] = {cost, k};
                        });
                        const size_t keep =
                            std::min<size_t>(size_t(config.hinge_starts), hc.size());
                        std::partial_sort(hc.begin(), hc.begin() + long(keep), hc.end());
                        std::vector<Eigen::Isometry3d> fitted(keep);
                        tbb::parallel_for(size_t(0), keep, [&](size_t k) {
                            fitted[k] = fit_rigid(bp, bn, hinge[hc[k].second]);
                        });
                        for (const auto& M : fitted) {
                            label_motion.push_back(M);
                            label_inverse.push_back(M.inverse());
                        }
                        refill();
                        if (!P.active.empty()) P.active.resize(size_t(L), 0);
                    }
                }
                std::vector<int> trial = solve_dp();
                if (config.limb_refit) {
                    // The chosen motions refitted on each part's samples (new labels), and
                    // the tree solved again with them.
                    const int L0 = L;
                    for (size_t q = 0; q < order.size(); ++q) {
                        std::vector<Eigen::Vector3f> pp, pn;
                        int chosen = -1;
                        for (size_t i : limb)
                            if (labels[i] == order[q]) {
                                pp.push_back(S.point(int(i)).cast<float>());
                                pn.push_back(S.normal(int(i)).cast<float>());
                                chosen = trial[i];
                            }
                        if (pp.size() < 6 || chosen < 0) continue;
                        label_motion.push_back(fit_rigid(pp, pn, label_motion[size_t(chosen)]));
                        label_inverse.push_back(label_motion.back().inverse());
                    }
                    if (int(label_motion.size()) > L0) {
                        refill();
                        if (!P.active.empty()) P.active.resize(size_t(L), 0);
                        trial = solve_dp();
                    }
                }
                // The limb's source energy as it is, on the same terms.
                const auto limb_energy = [&](const std::vector<int>& lab) {
                    double c = 0;
                    for (size_t i : limb) c += P.data[i * size_t(L) + size_t(lab[i])];
                    for (size_t e = 0; e < source_edges; ++e) {
                        const int a = P.edges[e].a, b = P.edges[e].b;
                        if (parent[size_t(labels[size_t(a)])] == -2 &&
                            parent[size_t(labels[size_t(b)])] == -2)
                            continue;
                        c += P.pairwise(int(e), lab[size_t(a)], lab[size_t(b)]);
                    }
                    return c;
                };
                const double now = limb_energy(labels), then = limb_energy(trial);
                if (!(then < now - config.limb_gain)) continue;
                // Make it: the limb relabelled, the target relabelled to match, the labelling
                // expanded again.
                ++tries;
                tried.push_back({A, B});
                labels = trial;
                // The target samples the limb now lands on take its labels (consistency).
                for (size_t i : limb) {
                    const int j = P.partner[i * size_t(L) + size_t(labels[i])];
                    if (j >= 0) labels[size_t(j)] = labels[i];
                }
                if (!P.active.empty())
                    for (size_t i : limb) P.active[size_t(labels[i])] = 1;
                relabel_target(labels);
                expand_again();
                const double e_after = energy(P, labels).total();
                // Kept even when the energy rose: a leg put right can first tear its
                // neighbour's seam, put right by the next move; the best labelling seen is
                // what is kept in the end.
                moved_limb = true;
                if (e_after < best_energy) {
                    best_energy = e_after;
                    best_labels = labels;
                    best_active = P.active;
                    R.limb_moves = size_t(tries);
                }
            }
        }
        if (!moved_limb) break;
    }
    labels = best_labels;
    P.active = best_active;
    if (!P.active.empty()) P.active.resize(size_t(L), 0);  // labels added since: unused
    R.final_energy = energy(P, labels);
    R.expansion.final = R.final_energy;
    // Parts: the labels the source uses, largest first.
    std::vector<int> count(size_t(L), 0);
    for (size_t i = 0; i < ns; ++i) ++count[size_t(labels[i])];
    std::vector<int> used;
    for (int l = 0; l < L; ++l)
        if (count[size_t(l)] > 0) used.push_back(l);
    std::stable_sort(used.begin(), used.end(),
                     [&](int a, int b) { return count[size_t(a)] > count[size_t(b)]; });
    R.labels_used = used.size();
    std::vector<int> part_of(size_t(L), -1);
    for (size_t k = 0; k < used.size(); ++k) part_of[size_t(used[k])] = int(k);
    std::vector<int> sample_part(ns);
    for (size_t i = 0; i < ns; ++i) sample_part[i] = part_of[size_t(labels[i])];
    std::vector<Eigen::Isometry3d> transforms;
    for (int l : used) transforms.push_back(label_motion[size_t(l)]);
    // Joints: one per pair of parts whose seam (source edges between them) is a hinge: the
    // point x that both motions take to one place, T_a x = T_b x, i.e. on the axis of the
    // relative motion T_b^-1 T_a, chosen nearest the seam's centroid c:
    //   min |(R - I) x + t|^2 + mu |x - c|^2   (R, t of T_b^-1 T_a; mu fixes x along the axis)
    // kept where both motions put x within tau / 2 of each other and x lies within a sample
    // few sample spacings (3) of the seam; else the seam is a misfit, not a joint.
    std::map<std::pair<int, int>, std::pair<Eigen::Vector3d, int>> seam;
    for (size_t e = 0; e < source_edges; ++e) {
        const int a = sample_part[size_t(P.edges[e].a)], b = sample_part[size_t(P.edges[e].b)];
        if (a == b) continue;
        auto& js = seam[{std::min(a, b), std::max(a, b)}];
        if (js.second == 0) js.first.setZero();
        js.first += 0.5 * (node_point[size_t(P.edges[e].a)] + node_point[size_t(P.edges[e].b)]);
        js.second += 1;
    }
    for (const auto& [ab, js] : seam) {
        if (js.second < 2) continue;
        const Eigen::Vector3d c = js.first / double(js.second);
        const Eigen::Isometry3d rel =
            transforms[size_t(ab.second)].inverse() * transforms[size_t(ab.first)];
        const Eigen::Matrix3d A = rel.linear() - Eigen::Matrix3d::Identity();
        const double mu = 1e-2 * (A.transpose() * A).trace() / 3.0 + 1e-12;
        // Normal equations H x = b, solved by the core's dense solve (H dx = -g).
        const Eigen::Matrix3d H = A.transpose() * A + mu * Eigen::Matrix3d::Identity();
        const Eigen::Vector3d g = A.transpose() * rel.translation() - mu * c;
        Eigen::Vector3d x;
        double min_eigenvalue = 0, max_eigenvalue = 0;
        if (!icp::solve_symmetric(H, g, 0.0, x, min_eigenvalue, max_eigenvalue)) continue;
        if ((transforms[size_t(ab.first)] * x - transforms[size_t(ab.second)] * x).norm() >
                0.5 * tau ||
            (x - c).norm() > 3.0 * spacing)
            continue;
        R.joints.push_back({ab.first, ab.second, x, double(js.second)});
    }
    R.seconds.labelling = since(t);

    // 5. Refinement: per-part ICP with joints.
    if (config.refine) {
        t = Clock::now();
        report("refinement", 5);
        const std::vector<int> pick = farthest_point_samples(S.cloud.points, config.refine_points);
        std::vector<Eigen::Vector3d> pts, nrm;
        std::vector<int> part;
        for (int i : pick) {
            pts.push_back(S.cloud.points[size_t(i)].cast<double>());
            nrm.push_back(S.cloud.normals[size_t(i)].cast<double>());
            icp::Match m;
            (void)source_samples.find(S.cloud.points[size_t(i)],
                                      std::numeric_limits<float>::infinity(), m);
            part.push_back(sample_part[size_t(m.index)]);
        }
        PiecewiseRigidModel model(pts, nrm, part, transforms, spacing);
        const icp::DataTermConfig data = data_config(0.01 * D);
        icp::PointToTargetTerm forward(*T.tree, data, 1.0 / double(pts.size()));
        icp::TargetToModelTerm backward(sample_cloud(T), data, 1.0 / double(nt));
        double seam_edges = 0;
        for (const auto& j : R.joints) seam_edges += j.weight;
        JointTerm joints(model, R.joints, config.joint_weight / std::max(1.0, seam_edges));
        std::vector<icp::Term*> terms = {&forward, &backward};
        if (!R.joints.empty()) terms.push_back(&joints);
        icp::SolverConfig sc;
        sc.max_iterations = config.refine_iterations;
        sc.tolerance = 1e-4;
        R.refinement = icp::minimise(model, terms, sc);
        transforms = model.transforms();
        R.seconds.refinement = since(t);
    }

    // Every source point moves with the part of its nearest source sample.
    R.transforms = transforms;
    R.part_size.assign(transforms.size(), 0);
    const size_t n = S.cloud.size();
    R.labels.resize(n);
    R.points.resize(n);
    R.normals.resize(n);
    tbb::parallel_for(size_t(0), n, [&](size_t i) {
        icp::Match m;
        (void)source_samples.find(S.cloud.points[i], std::numeric_limits<float>::infinity(), m);
        const int p = sample_part[size_t(m.index)];
        R.labels[i] = p;
        R.points[i] = transforms[size_t(p)] * S.cloud.points[i].cast<double>();
        R.normals[i] = transforms[size_t(p)].linear() * S.cloud.normals[i].cast<double>();
    });
    for (int p : R.labels) ++R.part_size[size_t(p)];
    R.target_labels.assign(T.cloud.size(), -1);
    tbb::parallel_for(size_t(0), T.cloud.size(), [&](size_t i) {
        icp::Match m;
        (void)target_samples.find(T.cloud.points[i], std::numeric_limits<float>::infinity(), m);
        R.target_labels[i] = part_of[size_t(labels[ns + size_t(m.index)])];
    });
    R.seconds.total = since(t_start);
    return R;
}

deform::NonRigidResult refine_nonrigid(const TriMesh& source, const ArticulateResult& result,
                                       const deform::Target& target,
                                       const deform::NonRigidConfig& config) {
    deform::NonRigidRegistration reg(source, config);
    std::vector<Eigen::Isometry3d> motion;
    motion.reserve(result.labels.size());
    for (int p : result.labels) motion.push_back(result.transforms[size_t(p)]);
    reg.initialise(motion);  // checks the vertex count
    return reg.register_to(target, {});
}

}  // namespace vscan::articulate
