#include "trackers/deform/deformation_graph.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <queue>
#include <stdexcept>
#include <unordered_map>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "icp/correspondence.hpp"
#include "icp/se3.hpp"

namespace vscan::deform {
namespace {

using Adjacency = std::vector<std::vector<std::pair<int, double>>>;  // (vertex, edge length)

Adjacency mesh_adjacency(const TriMesh& mesh, const std::vector<Eigen::Vector3d>& v) {
    Adjacency adj(v.size());
    for (auto e : mesh.edges()) {
        const auto h = mesh.halfedge_handle(e, 0);
        const int a = mesh.from_vertex_handle(h).idx(), b = mesh.to_vertex_handle(h).idx();
        const double len = (v[size_t(a)] - v[size_t(b)]).norm();
        adj[size_t(a)].emplace_back(b, len);
        adj[size_t(b)].emplace_back(a, len);
    }
    return adj;
}

/// Greedy node sampling: a vertex farther than `spacing` (geodesic: along the edges) from
/// every node so far becomes a node. Visits vertices in index order (deterministic).
std::vector<int> sample_nodes_geodesic(const Adjacency& adj, double spacing) {
    const size_t n = adj.size();
    std::vector<double> dist(n, std::numeric_limits<double>::infinity());
    std::vector<int> nodes;
    using Entry = std::pair<double, int>;
    for (size_t s = 0; s < n; ++s) {
        if (dist[s] <= spacing) continue;
        nodes.push_back(int(s));
        std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
        dist[s] = 0;
        queue.emplace(0.0, int(s));
        while (!queue.empty()) {
            const auto [d, v] = queue.top();
            queue.pop();
            if (d > dist[size_t(v)]) continue;
            for (const auto& [u, len] : adj[size_t(v)]) {
                const double nd = d + len;
                if (nd < dist[size_t(u)] && nd <= spacing) {
                    dist[size_t(u)] = nd;
                    queue.emplace(nd, u);
                }
            }
        }
    }
    return nodes;
}

std::vector<int> sample_nodes_euclidean(const std::vector<Eigen::Vector3d>& v, double spacing) {
    // A uniform grid of cell `spacing`: a node's neighbours within spacing are in 27 cells.
    const auto key = [&](const Eigen::Vector3i& c) {
        return (int64_t(c.x()) * 73856093) ^ (int64_t(c.y()) * 19349663) ^
               (int64_t(c.z()) * 83492791);
    };
    std::unordered_map<int64_t, std::vector<int>> grid;
    std::vector<int> nodes;
    for (size_t i = 0; i < v.size(); ++i) {
        const Eigen::Vector3i c = (v[i] / spacing).array().floor().cast<int>();
        bool covered = false;
        for (int dz = -1; dz <= 1 && !covered; ++dz)
            for (int dy = -1; dy <= 1 && !covered; ++dy)
                for (int dx = -1; dx <= 1 && !covered; ++dx) {
                    const auto it = grid.find(key(c + Eigen::Vector3i(dx, dy, dz)));
                    if (it == grid.end()) continue;
                    for (int j : it->second)
                        if ((v[size_t(j)] - v[i]).norm() <= spacing) {
                            covered = true;
                            break;
                        }
                }
        if (covered) continue;
        nodes.push_back(int(i));
        grid[key(c)].push_back(int(i));
    }
    return nodes;
}

/// Per vertex, its K nearest nodes along the mesh (multi-source Dijkstra keeping K labels per
/// vertex, up to `radius`): (node index, distance), nearest first.
std::vector<std::vector<std::pair<int, double>>> nearest_nodes_geodesic(
    const Adjacency& adj, const std::vector<int>& nodes, int K, double radius) {
    const size_t n = adj.size();
    std::vector<std::vector<std::pair<int, double>>> labels(n);
    struct Entry {
        double d;
        int vertex, node;
        bool operator>(const Entry& o) const {
            return d != o.d ? d > o.d : (vertex != o.vertex ? vertex > o.vertex : node > o.node);
        }
    };
    std::priority_queue<Entry, std::vector<Entry>, std::greater<>> queue;
    for (size_t j = 0; j < nodes.size(); ++j) queue.push({0.0, nodes[j], int(j)});
    const auto has = [&](int v, int j) {
        for (const auto& l : labels[size_t(v)])
            if (l.first == j) return true;
        return false;
    };
    while (!queue.empty()) {
        const Entry e = queue.top();
        queue.pop();
        auto& lv = labels[size_t(e.vertex)];
        if (int(lv.size()) >= K || has(e.vertex, e.node)) continue;
        lv.emplace_back(e.node, e.d);
        for (const auto& [u, len] : adj[size_t(e.vertex)]) {
            const double nd = e.d + len;
            if (nd <= radius && int(labels[size_t(u)].size()) < K && !has(u, e.node))
                queue.push({nd, u, e.node});
        }
    }
    return labels;
}

/// Sumner et al. 2007 eq. 3: w_j = (1 - d_j / d_max)^2 over the k nearest, d_max the distance
/// of the (k+1)-th (or 1.5 x the farthest found when fewer exist), normalised to sum 1.
void skin(const std::vector<std::pair<int, double>>& nearest, int k, std::vector<int>& nodes,
          std::vector<double>& weights) {
    nodes.clear();
    weights.clear();
    if (nearest.empty()) return;
    const size_t used = std::min(nearest.size(), size_t(k));
    const double d_max = nearest.size() > size_t(k) ? nearest[size_t(k)].second
                                                    : 1.5 * nearest[used - 1].second + 1e-12;
    std::vector<std::pair<int, double>> w;
    double sum = 0;
    for (size_t i = 0; i < used; ++i) {
        const double a = std::max(0.0, 1.0 - nearest[i].second / std::max(d_max, 1e-300));
        w.emplace_back(nearest[i].first, a * a);
        sum += a * a;
    }
    if (!(sum > 0)) {  // all at d_max: equal weights
        for (auto& p : w) p.second = 1.0;
        sum = double(w.size());
    }
    std::sort(w.begin(), w.end());
    for (const auto& [j, a] : w) {
        if (a <= 0) continue;
        nodes.push_back(j);
        weights.push_back(a / sum);
    }
}

}  // namespace

DeformationGraph build_graph(const TriMesh& mesh, const GraphConfig& config) {
    if (mesh.n_vertices() == 0)
        throw std::invalid_argument("deformation graph: the mesh has no vertices");
    std::vector<Eigen::Vector3d> v(mesh.n_vertices());
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
    for (auto vh : mesh.vertices()) {
        const auto& p = mesh.point(vh);
        v[size_t(vh.idx())] = {p[0], p[1], p[2]};
        lo = lo.cwiseMin(v[size_t(vh.idx())]);
        hi = hi.cwiseMax(v[size_t(vh.idx())]);
    }
    const double diagonal = (hi - lo).norm();
    DeformationGraph g;
    g.spacing = std::max(config.node_spacing * diagonal, 1e-12);
    const int k = std::max(1, config.neighbours);
    const bool geodesic = config.geodesic && mesh.n_faces() > 0;
    std::vector<std::vector<std::pair<int, double>>> nearest(v.size());
    if (geodesic) {
        const Adjacency adj = mesh_adjacency(mesh, v);
        g.node_vertex = sample_nodes_geodesic(adj, g.spacing);
        nearest = nearest_nodes_geodesic(adj, g.node_vertex, k + 1, 4.0 * g.spacing);
    } else {
        g.node_vertex = sample_nodes_euclidean(v, g.spacing);
    }
    for (int j : g.node_vertex) g.nodes.push_back(v[size_t(j)]);
    // Euclidean k+1 nearest nodes (and the fallback for any vertex the geodesic search left
    // without a node: an isolated vertex).
    icp::PointCloud node_cloud;
    for (const auto& p : g.nodes) node_cloud.points.push_back(p.cast<float>());
    const icp::KdTreeSearch tree(node_cloud);
    tbb::parallel_for(tbb::blocked_range<size_t>(0, v.size(), 512), [&](const auto& r) {
        std::vector<unsigned> idx(size_t(k) + 1);
        std::vector<float> d2(size_t(k) + 1);
        for (size_t i = r.begin(); i != r.end(); ++i) {
            if (!nearest[i].empty()) continue;
            const size_t found = tree.knn(v[i].cast<float>(), size_t(k) + 1, idx.data(), d2.data());
            for (size_t m = 0; m < found; ++m)
                nearest[i].emplace_back(int(idx[m]), std::sqrt(double(d2[m])));
        }
    });
    g.vertex_nodes.resize(v.size());
    g.vertex_weights.resize(v.size());
    std::vector<std::pair<int, int>> edges;
    for (size_t i = 0; i < v.size(); ++i) {
        skin(nearest[i], k, g.vertex_nodes[i], g.vertex_weights[i]);
        const auto& nodes = g.vertex_nodes[i];
        for (size_t a = 0; a < nodes.size(); ++a)
            for (size_t b = a + 1; b < nodes.size(); ++b) edges.emplace_back(nodes[a], nodes[b]);
    }
    std::sort(edges.begin(), edges.end());
    edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
    g.edges = std::move(edges);
    return g;
}

// ---------------------------------------------------------------------------------------------
DeformationModel::DeformationModel(DeformationGraph graph, std::vector<Eigen::Vector3d> vertices,
                                   std::vector<Eigen::Vector3d> normals)
    : graph_(std::move(graph)),
      vertices_(std::move(vertices)),
      normals_(std::move(normals)),
      R_(graph_.nodes.size(), Eigen::Matrix3d::Identity()),
      t_(graph_.nodes.size(), Eigen::Vector3d::Zero()),
      layout_(int(graph_.nodes.size()), 6) {
    if (graph_.vertex_nodes.size() != vertices_.size())
        throw std::invalid_argument(
            "DeformationModel: the graph was built for another vertex count");
    if (!normals_.empty() && normals_.size() != vertices_.size())
        throw std::invalid_argument("DeformationModel: normals and vertices differ in count");
    moved_.resize(vertices_.size());
    moved_normals_.resize(normals_.size());
    update();
}

void DeformationModel::update() {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, vertices_.size(), 1024), [&](const auto& r) {
        for (size_t i = r.begin(); i != r.end(); ++i) {
            const auto& nodes = graph_.vertex_nodes[i];
            const auto& w = graph_.vertex_weights[i];
            Eigen::Vector3d p = Eigen::Vector3d::Zero(), n = Eigen::Vector3d::Zero();
            for (size_t m = 0; m < nodes.size(); ++m) {
                const size_t j = size_t(nodes[m]);
                p += w[m] * (R_[j] * (vertices_[i] - graph_.nodes[j]) + graph_.nodes[j] + t_[j]);
                if (!normals_.empty()) n += w[m] * (R_[j] * normals_[i]);
            }
            moved_[i] = nodes.empty() ? vertices_[i] : p;
            if (!normals_.empty()) {
                const double len = n.norm();
                moved_normals_[i] = len > 0 ? Eigen::Vector3d(n / len) : normals_[i];
            }
        }
    });
}

Eigen::Vector3d DeformationModel::normal(size_t i) const {
    return normals_.empty() ? icp::Model::normal(i) : moved_normals_[i];
}

void DeformationModel::jacobian(size_t i, icp::PointJacobian& J) const {
    const auto& nodes = graph_.vertex_nodes[i];
    const auto& w = graph_.vertex_weights[i];
    J.blocks = nodes;
    J.J.resize(3, Eigen::Index(6 * nodes.size()));
    for (size_t m = 0; m < nodes.size(); ++m) {
        const size_t j = size_t(nodes[m]);
        const Eigen::Vector3d a = R_[j] * (vertices_[i] - graph_.nodes[j]);
        J.J.block<3, 3>(0, Eigen::Index(6 * m)) = -w[m] * icp::skew(a);
        J.J.block<3, 3>(0, Eigen::Index(6 * m + 3)) = w[m] * Eigen::Matrix3d::Identity();
    }
}

void DeformationModel::retract(const Eigen::VectorXd& dx) {
    for (size_t j = 0; j < R_.size(); ++j) {
        const Eigen::Index o = Eigen::Index(6 * j);
        R_[j] = icp::exp_so3(dx.segment<3>(o)) * R_[j];
        t_[j] += dx.segment<3>(o + 3);
    }
    update();
}

std::vector<double> DeformationModel::state() const {
    std::vector<double> s;
    s.reserve(12 * R_.size());
    for (size_t j = 0; j < R_.size(); ++j) {
        s.insert(s.end(), R_[j].data(), R_[j].data() + 9);
        s.insert(s.end(), t_[j].data(), t_[j].data() + 3);
    }
    return s;
}

void DeformationModel::set_state(const std::vector<double>& s) {
    if (s.size() != 12 * R_.size())
        throw std::invalid_argument("DeformationModel: wrong state size");
    for (size_t j = 0; j < R_.size(); ++j) {
        R_[j] = Eigen::Map<const Eigen::Matrix3d>(s.data() + 12 * j);
        t_[j] = Eigen::Map<const Eigen::Vector3d>(s.data() + 12 * j + 9);
    }
    update();
}

double DeformationModel::step_size(const Eigen::VectorXd& dx) const {
    double s = 0;
    for (size_t j = 0; j < R_.size(); ++j) {
        const Eigen::Index o = Eigen::Index(6 * j);
        s = std::max({s, dx.segment<3>(o).norm(), dx.segment<3>(o + 3).norm() / graph_.spacing});
    }
    return s;
}

void DeformationModel::apply_rigid(const Eigen::Isometry3d& T) {
    for (size_t j = 0; j < R_.size(); ++j) {
        R_[j] = T.linear() * R_[j];
        t_[j] = T * (graph_.nodes[j] + t_[j]) - graph_.nodes[j];
    }
    update();
}

void DeformationModel::set_node_motions(const std::vector<Eigen::Isometry3d>& motions) {
    if (motions.size() != R_.size())
        throw std::invalid_argument("set_node_motions: " + std::to_string(motions.size()) +
                                    " motions for " + std::to_string(R_.size()) + " nodes");
    for (size_t j = 0; j < R_.size(); ++j) {
        R_[j] = motions[j].linear();
        t_[j] = motions[j] * graph_.nodes[j] - graph_.nodes[j];
    }
    update();
}

// ---------------------------------------------------------------------------------------------
Eigen::Vector3d GraphSmoothnessTerm::residual(int j, int k) const {
    const auto& g = model_->graph().nodes;
    return model_->rotation(j) * (g[size_t(k)] - g[size_t(j)]) + g[size_t(j)] +
           model_->translation(j) - (g[size_t(k)] + model_->translation(k));
}

void GraphSmoothnessTerm::declare(const icp::Model&, icp::SparsityPattern& pattern) const {
    for (const auto& [j, k] : model_->graph().edges) pattern.add_pair(j, k);
}

void GraphSmoothnessTerm::linearise(const icp::Model&, icp::NormalEquations& equations) const {
    const auto& edges = model_->graph().edges;
    const auto& g = model_->graph().nodes;
    equations.accumulate(2 * edges.size(), [&](size_t e, icp::NormalEquations& eq) {
        // Edge e / 2, from its first node (e even) or its second.
        const auto [a, b] = edges[e / 2];
        const int j = e % 2 ? b : a, k = e % 2 ? a : b;
        Eigen::Matrix<double, 3, 12> J = Eigen::Matrix<double, 3, 12>::Zero();
        // Columns in block order (a < b): j's dw and dt, k's dt.
        const int cj = j < k ? 0 : 6, ck = j < k ? 6 : 0;
        J.block<3, 3>(0, cj) = -icp::skew(model_->rotation(j) * (g[size_t(k)] - g[size_t(j)]));
        J.block<3, 3>(0, cj + 3).setIdentity();
        J.block<3, 3>(0, ck + 3) = -Eigen::Matrix3d::Identity();
        thread_local std::vector<int> blocks(2);
        blocks[0] = std::min(j, k);
        blocks[1] = std::max(j, k);
        eq.add(blocks, J, residual(j, k), weight_);
    });
}

double GraphSmoothnessTerm::cost(const icp::Model&, const Eigen::VectorXd&) const {
    double sum = 0;
    for (const auto& [a, b] : model_->graph().edges)
        sum += residual(a, b).squaredNorm() + residual(b, a).squaredNorm();
    return weight_ * sum;
}

}  // namespace vscan::deform
