#include "trackers/deform/nonrigid.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <string>

#include "icp/correspondence.hpp"
#include "icp/solver.hpp"
#include "icp/terms.hpp"
#include "raycast/mesh_correspondence.hpp"
#include "raycast/mesh_raycast.hpp"
#include "trackers/deform/robust_terms.hpp"

namespace vscan::deform {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// s0 (s1 / s0)^(k / (n - 1)): from s0 at the first stage to s1 at the last (linearly when an
/// end is 0, which a geometric sequence cannot reach).
double geometric(double s0, double s1, int k, int n) {
    if (n <= 1) return s1;
    const double t = double(k) / double(n - 1);
    if (!(s0 > 0) || !(s1 > 0)) return s0 + t * (s1 - s0);
    return s0 * std::pow(s1 / s0, t);
}

}  // namespace

void mesh_vertices(const TriMesh& mesh, std::vector<Eigen::Vector3d>& vertices,
                   std::vector<Eigen::Vector3d>& normals) {
    vertices.assign(mesh.n_vertices(), Eigen::Vector3d::Zero());
    for (auto v : mesh.vertices()) {
        const auto& p = mesh.point(v);
        vertices[size_t(v.idx())] = {p[0], p[1], p[2]};
    }
    normals.clear();
    if (mesh.n_faces() == 0) return;
    normals.assign(mesh.n_vertices(), Eigen::Vector3d::Zero());
    for (auto f : mesh.faces()) {
        int idx[3], k = 0;
        for (auto v : mesh.fv_range(f)) {
            if (k < 3) idx[k] = v.idx();
            ++k;
        }
        if (k != 3) continue;
        const Eigen::Vector3d& a = vertices[size_t(idx[0])];
        const Eigen::Vector3d n =
            (vertices[size_t(idx[1])] - a).cross(vertices[size_t(idx[2])] - a);
        for (int i : idx) normals[size_t(i)] += n;  // |n| = twice the area: area weighting
    }
    for (auto& n : normals) {
        const double len = n.norm();
        n = len > 0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Constant(NAN);
    }
}

Target make_target(const TriMesh& mesh) {
    if (mesh.n_vertices() == 0) throw std::invalid_argument("the target has no vertices");
    std::vector<Eigen::Vector3d> v, n;
    mesh_vertices(mesh, v, n);
    Target t;
    for (size_t i = 0; i < v.size(); ++i) {
        t.cloud.points.push_back(v[i].cast<float>());
        if (!n.empty())
            t.cloud.normals.push_back(n[i].allFinite() ? n[i].cast<float>()
                                                       : Eigen::Vector3f(0, 0, 1));
    }
    if (mesh.n_faces() > 0)
        t.mesh = std::make_shared<const TriMesh>(mesh);
    else
        icp::estimate_normals(t.cloud);
    return t;
}

Target make_target(icp::PointCloud cloud) {
    if (cloud.empty()) throw std::invalid_argument("the target has no points");
    Target t;
    t.cloud = std::move(cloud);
    if (!icp::normals_usable(t.cloud)) icp::estimate_normals(t.cloud);
    return t;
}

NonRigidRegistration::NonRigidRegistration(const TriMesh& source, const NonRigidConfig& config)
    : config_(config) {
    if (source.n_vertices() == 0) throw std::invalid_argument("the source has no vertices");
    std::vector<Eigen::Vector3d> v, n;
    mesh_vertices(source, v, n);
    icp::PointCloud cloud;
    for (const auto& p : v) cloud.points.push_back(p.cast<float>());
    diagonal_ = icp::bounding_diagonal(cloud);
    if (!(diagonal_ > 0)) throw std::invalid_argument("the source has zero extent");
    if (n.empty()) {  // a point cloud: PCA normals
        icp::estimate_normals(cloud);
        for (const auto& m : cloud.normals) n.push_back(m.cast<double>());
    }
    for (auto& m : n)
        if (!m.allFinite()) m = Eigen::Vector3d(0, 0, 1);  // isolated vertex
    model_ = std::make_unique<DeformationModel>(build_graph(source, config.graph), std::move(v),
                                                std::move(n));
}

NonRigidRegistration::~NonRigidRegistration() = default;

const DeformationModel& NonRigidRegistration::model() const { return *model_; }

void NonRigidRegistration::initialise(const std::vector<Eigen::Isometry3d>& vertex_motions) {
    if (vertex_motions.size() != model_->size())
        throw std::invalid_argument("initialise: " + std::to_string(vertex_motions.size()) +
                                    " motions for " + std::to_string(model_->size()) + " vertices");
    std::vector<Eigen::Isometry3d> nodes;
    for (int v : model_->graph().node_vertex) nodes.push_back(vertex_motions[size_t(v)]);
    model_->set_node_motions(nodes);
}

void NonRigidRegistration::compose(const std::vector<Eigen::Isometry3d>& vertex_motions) {
    if (vertex_motions.size() != model_->size())
        throw std::invalid_argument("compose: " + std::to_string(vertex_motions.size()) +
                                    " motions for " + std::to_string(model_->size()) + " vertices");
    const DeformationGraph& g = model_->graph();
    std::vector<Eigen::Isometry3d> nodes(g.nodes.size());
    for (size_t j = 0; j < g.nodes.size(); ++j) {
        // The node's motion now: x -> R_j (x - g_j) + g_j + t_j.
        Eigen::Isometry3d current = Eigen::Isometry3d::Identity();
        current.linear() = model_->rotation(int(j));
        current.translation() = model_->node_position(int(j)) - current.linear() * g.nodes[j];
        nodes[j] = vertex_motions[size_t(g.node_vertex[j])] * current;
    }
    model_->set_node_motions(nodes);
}

std::vector<double> NonRigidRegistration::state() const { return model_->state(); }

void NonRigidRegistration::set_state(const std::vector<double>& state) { model_->set_state(state); }

NonRigidResult NonRigidRegistration::register_to(const Target& target,
                                                 const std::vector<Landmark>& landmarks,
                                                 const Progress& progress) {
    const auto t0 = std::chrono::steady_clock::now();
    DeformationModel& model = *model_;
    const size_t nv = model.size();
    for (const auto& l : landmarks)
        if (l.source_vertex < 0 || size_t(l.source_vertex) >= nv)
            throw std::out_of_range("landmark names source vertex " +
                                    std::to_string(l.source_vertex) + ", the source has " +
                                    std::to_string(nv));
    if (target.cloud.empty()) throw std::invalid_argument("the target has no points");

    // The target search: closest points on the triangles of a mesh, else of the points.
    std::unique_ptr<raycast::MeshScene> scene;
    std::unique_ptr<icp::CorrespondenceSearch> search;
    const bool faces = config_.closest_on_faces && target.mesh && target.mesh->n_faces() > 0;
    if (faces && config_.search_vertices > 0) {
        search = std::make_unique<LocalMeshSearch>(*target.mesh, config_.search_vertices);
    } else if (faces) {
        scene = std::make_unique<raycast::MeshScene>(*target.mesh);
        search = std::make_unique<raycast::MeshCorrespondence>(*scene);
    } else {
        search = std::make_unique<icp::KdTreeSearch>(target.cloud);
    }

    // A mesh target's normals smoothed over a few rings (robust_terms.hpp): the plane of the
    // source-to-target matches and the normal test of both directions.
    icp::PointCloud data_cloud = target.cloud;
    std::unique_ptr<NormalOverrideSearch> smoothed;
    const icp::CorrespondenceSearch* match_search = search.get();
    if (config_.normal_rings > 0 && target.mesh && target.mesh->n_faces() > 0 &&
        target.mesh->n_vertices() == target.cloud.size()) {
        std::vector<Eigen::Vector3f> normals = smoothed_normals(*target.mesh, config_.normal_rings);
        if (!data_cloud.has_normals()) data_cloud.normals.assign(data_cloud.size(), {0, 0, 1});
        for (size_t i = 0; i < normals.size(); ++i)
            if (normals[i].allFinite()) data_cloud.normals[i] = normals[i];
        smoothed = std::make_unique<NormalOverrideSearch>(
            *search, faces ? face_vertices(*target.mesh) : std::vector<Eigen::Vector3i>{},
            data_cloud.normals);
        match_search = smoothed.get();
    }

    const double D = diagonal_;
    icp::DataTermConfig data;
    data.plane_weight = config_.plane_weight;
    data.point_weight = config_.point_weight;
    data.kernel.type = config_.kernel;
    data.max_normal_angle_deg = config_.max_normal_angle_deg;
    data.max_distance = float(config_.max_distance_start * D);
    data.kernel.scale = float(config_.kernel_scale_start * D);
    // A cloud target's border points (a depth view's silhouette): a vertex whose closest point
    // is one has no data of its own (the part the view does not show), not a match there.
    std::vector<char> border;
    if (config_.drop_border && !(target.mesh && target.mesh->n_faces() > 0))
        border = border_points(target.cloud);
    ModelToTargetTerm data_term(*match_search, data, 1.0 / double(nv), smoothed.get(),
                                std::move(border));
    GraphSmoothnessTerm smooth(model, 0.0);
    std::vector<icp::LandmarkTerm::Pair> pairs;
    for (const auto& l : landmarks) pairs.push_back({size_t(l.source_vertex), l.target});
    icp::LandmarkTerm landmark_term(
        pairs, pairs.empty() ? 0.0 : config_.landmark_weight / double(pairs.size()));
    icp::TargetToModelTerm reverse_term(data_cloud, data,
                                        config_.symmetric_weight / double(data_cloud.size()));
    std::vector<icp::Term*> terms = {&data_term, &smooth};
    if (!pairs.empty()) terms.push_back(&landmark_term);
    if (config_.symmetric_weight > 0) terms.push_back(&reverse_term);

    data_term.update(model);
    if (data_term.report(model).inliers == 0 && pairs.empty())
        throw std::runtime_error("no source vertex has a target point within " +
                                 std::to_string(data.max_distance) + " (" +
                                 std::to_string(config_.max_distance_start) +
                                 " of the source's diagonal): the shapes do not overlap");

    const size_t edge_rows = std::max<size_t>(1, 2 * model.graph().edges.size());
    NonRigidResult result;
    const int stages = std::max(1, config_.stages);
    for (int s = 0; s < stages; ++s) {
        const auto ts = std::chrono::steady_clock::now();
        const double stiffness =
            geometric(config_.stiffness_start, config_.stiffness_end, s, stages);
        smooth.set_weight(stiffness / double(edge_rows));
        data_term.config().max_distance =
            float(geometric(config_.max_distance_start, config_.max_distance_end, s, stages) * D);
        data_term.config().kernel.scale =
            float(geometric(config_.kernel_scale_start, config_.kernel_scale_end, s, stages) * D);
        reverse_term.config() = data_term.config();
        if (smoothed)
            reverse_term.config().max_normal_angle_deg = config_.max_normal_angle_reverse_deg;
        icp::SolverConfig solver;
        solver.solver = icp::SolverType::LevenbergMarquardt;
        solver.max_iterations = config_.iterations;
        solver.tolerance = config_.tolerance;
        solver.storage = icp::Storage::Auto;
        // The terms' coupling is that of the model's points and graph: the same every stage and
        // frame, unless landmarks or the symmetric term come and go.
        if (!workspace_ || terms.size() != workspace_terms_) {
            workspace_ = std::make_unique<icp::SolverWorkspace>();
            workspace_terms_ = terms.size();
        }
        const icp::SolverReport report = icp::minimise(model, terms, solver, workspace_.get());
        StageReport st;
        st.stiffness = stiffness;
        st.iterations = report.iterations;
        st.energy = report.cost;
        for (const auto& t : report.terms) {
            if (t.name == data_term.name()) {
                st.data = t.cost;
                st.rmse = t.rmse;
                st.inlier_ratio = double(t.inliers) / double(nv);
            } else if (t.name == smooth.name()) {
                st.smoothness = t.cost;
            } else if (t.name == landmark_term.name()) {
                st.landmarks = t.cost;
            }
        }
        st.seconds = seconds_since(ts);
        result.stages.push_back(st);
        if (progress) progress(s + 1, stages);
    }

    result.vertices = model.moved();
    result.normals.resize(nv);
    result.matched.assign(nv, Eigen::Vector3d::Constant(NAN));
    result.distance.assign(nv, NAN);
    const float gate = data_term.config().max_distance;
    for (size_t i = 0; i < nv; ++i) {
        result.normals[i] = model.normal(i);
        icp::Match m;
        if (search->find(result.vertices[i].cast<float>(), gate * gate, m)) {
            result.matched[i] = m.point.cast<double>();
            result.distance[i] = std::sqrt(double(m.distance_sq));
        }
    }
    result.seconds = seconds_since(t0);
    return result;
}

}  // namespace vscan::deform
