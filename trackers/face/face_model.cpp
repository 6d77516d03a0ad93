#include "trackers/face/face_model.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <map>
#include <numeric>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "icp/se3.hpp"
#include "trackers/face/landmarks.hpp"

namespace vscan::face {
namespace {

namespace fs = std::filesystem;

double gauss(double du, double dv, double su, double sv) {
    return std::exp(-0.5 * (du * du / (su * su) + dv * dv / (sv * sv)));
}

double smoothstep(double a, double b, double x) {
    const double t = std::clamp((x - a) / (b - a), 0.0, 1.0);
    return t * t * (3 - 2 * t);
}

struct ObjData {
    std::vector<Eigen::Vector3f> v;
    std::vector<std::array<int, 3>> f;
};

/// Vertices (and, with `faces`, faces fan-triangulated) of an OBJ file, in file order.
ObjData read_obj(const std::string& path, bool faces) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot open mesh '" + path + "'");
    ObjData d;
    std::string line;
    size_t number = 0;
    while (std::getline(in, line)) {
        ++number;
        if (line.size() < 2) continue;
        if (line[0] == 'v' && (line[1] == ' ' || line[1] == '\t')) {
            std::istringstream s(line.substr(2));
            Eigen::Vector3f p;
            if (!(s >> p.x() >> p.y() >> p.z()) || !p.allFinite())
                throw std::runtime_error(path + ":" + std::to_string(number) +
                                         ": expected `v x y z`");
            d.v.push_back(p);
        } else if (faces && line[0] == 'f' && line[1] == ' ') {
            std::istringstream s(line.substr(2));
            std::vector<int> idx;
            std::string tok;
            while (s >> tok) {
                const int i = std::atoi(tok.c_str());
                if (i == 0)
                    throw std::runtime_error(path + ":" + std::to_string(number) +
                                             ": bad face index");
                idx.push_back(i > 0 ? i - 1 : int(d.v.size()) + i);
            }
            if (idx.size() < 3)
                throw std::runtime_error(path + ":" + std::to_string(number) +
                                         ": face with fewer than 3 corners");
            for (size_t k = 1; k + 1 < idx.size(); ++k) d.f.push_back({idx[0], idx[k], idx[k + 1]});
        }
    }
    if (d.v.empty()) throw std::runtime_error(path + ": no vertices");
    for (const auto& t : d.f)
        for (int i : t)
            if (i < 0 || i >= int(d.v.size()))
                throw std::runtime_error(path + ": a face names vertex " + std::to_string(i + 1) +
                                         " of " + std::to_string(d.v.size()));
    return d;
}

}  // namespace

std::vector<Eigen::Vector3f> BlendshapeRig::shape(const Eigen::VectorXd& x,
                                                  const Eigen::VectorXd& y) const {
    std::vector<Eigen::Vector3f> out = neutral;
    for (int k = 0; k < int(x.size()) && k < expressions(); ++k)
        if (x[k] != 0)
            for (size_t v = 0; v < out.size(); ++v) out[v] += float(x[k]) * deltas[size_t(k)][v];
    for (int j = 0; j < int(y.size()) && j < identities(); ++j)
        if (y[j] != 0)
            for (size_t v = 0; v < out.size(); ++v)
                out[v] += float(y[j]) * identity_deltas[size_t(j)][v];
    return out;
}

void BlendshapeRig::validate() const {
    if (neutral.empty() || triangles.empty())
        throw std::invalid_argument("blendshape rig: no neutral mesh");
    if (deltas.size() != names.size() || identity_deltas.size() != identity_names.size())
        throw std::invalid_argument("blendshape rig: one delta set per shape name");
    for (size_t k = 0; k < deltas.size(); ++k)
        if (deltas[k].size() != neutral.size())
            throw std::invalid_argument("blendshape rig: expression " + names[k] +
                                        " has another vertex count than the neutral");
    for (size_t k = 0; k < identity_deltas.size(); ++k)
        if (identity_deltas[k].size() != neutral.size())
            throw std::invalid_argument("blendshape rig: identity " + identity_names[k] +
                                        " has another vertex count than the neutral");
    for (const auto* set : {&face_vertices, &rigid_vertices})
        for (int v : *set)
            if (v < 0 || v >= int(neutral.size()))
                throw std::invalid_argument("blendshape rig: vertex set names a missing vertex");
    for (size_t k = 0; k < landmark_vertices.size(); ++k)
        if (landmark_vertices[k] < 0 || landmark_vertices[k] >= int(neutral.size()))
            throw std::invalid_argument("blendshape rig: landmark " + std::to_string(k) +
                                        " names vertex " + std::to_string(landmark_vertices[k]) +
                                        " of " + std::to_string(neutral.size()));
    for (int l : rigid_landmarks)
        if (l < 0 || l >= int(landmark_vertices.size()))
            throw std::invalid_argument("blendshape rig: rigid landmark " + std::to_string(l) +
                                        " of " + std::to_string(landmark_vertices.size()) +
                                        " landmarks");
}

BlendshapeRig default_face() {
    BlendshapeRig rig;
    // A front cap of an ellipsoid (half-width 7.5 cm, half-height 11 cm, depth 9 cm), gridded in
    // (u, v) in [-1, 1]^2, with features as offsets along the normal.
    const int n = 64;
    const double A = 0.075, B = 0.11, C = 0.09;
    std::vector<Eigen::Vector2d> uv;
    auto relief = [](double u, double v, double nose_scale) {
        double h = 0;
        h += 0.026 * nose_scale * gauss(u, v + 0.05, 0.09, 0.2);
        h += 0.006 * (gauss(u - 0.3, v - 0.36, 0.18, 0.06) + gauss(u + 0.3, v - 0.36, 0.18, 0.06));
        h -=
            0.009 * (gauss(u - 0.33, v - 0.22, 0.11, 0.08) + gauss(u + 0.33, v - 0.22, 0.11, 0.08));
        h += 0.007 * (gauss(u - 0.45, v + 0.1, 0.15, 0.15) + gauss(u + 0.45, v + 0.1, 0.15, 0.15));
        h += 0.009 * gauss(u, v + 0.42, 0.2, 0.05);
        h += 0.010 * gauss(u, v + 0.75, 0.2, 0.1);
        return h;
    };
    auto surface = [&](double u, double v, double nose_scale, double width) {
        const double lon = u * 1.35, lat = v * 1.2;
        const Eigen::Vector3d n(std::cos(lat) * std::sin(lon) / A, std::sin(lat) / B,
                                std::cos(lat) * std::cos(lon) / C);
        Eigen::Vector3d p(width * A * std::cos(lat) * std::sin(lon), B * std::sin(lat),
                          C * std::cos(lat) * std::cos(lon));
        return Eigen::Vector3d(p + relief(u, v, nose_scale) * n.normalized());
    };
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const double u = -1 + 2.0 * i / (n - 1), v = -1 + 2.0 * j / (n - 1);
            uv.emplace_back(u, v);
            rig.neutral.push_back(surface(u, v, 1.0, 1.0).cast<float>());
        }
    for (int j = 0; j + 1 < n; ++j)
        for (int i = 0; i + 1 < n; ++i) {
            const int a = j * n + i, b = a + 1, c = a + n, d = c + 1;
            // Outward (+z) winding: u grows along +x, v along +y.
            rig.triangles.push_back({a, b, d});
            rig.triangles.push_back({a, d, c});
        }
    auto field = [&](const std::string& name, auto f) {
        std::vector<Eigen::Vector3f> d(rig.neutral.size());
        for (size_t k = 0; k < d.size(); ++k)
            d[k] = f(uv[k].x(), uv[k].y(), rig.neutral[k].cast<double>()).template cast<float>();
        rig.names.push_back(name);
        rig.deltas.push_back(d);
    };
    using V = Eigen::Vector3d;
    field("jawOpen", [](double, double v, const V&) {
        const double s = smoothstep(-0.42, -0.62, v);
        return V(0, -0.022 * s, -0.006 * s);
    });
    for (int side : {1, -1}) {
        field(side > 0 ? "mouthSmile_L" : "mouthSmile_R", [side](double u, double v, const V&) {
            const double g = gauss(u - side * 0.22, v + 0.42, 0.12, 0.1);
            return V(side * 0.006 * g, 0.008 * g, -0.003 * g);
        });
    }
    for (int side : {1, -1}) {
        field(side > 0 ? "browUp_L" : "browUp_R", [side](double u, double v, const V&) {
            return V(0, 0.008 * gauss(u - side * 0.3, v - 0.4, 0.15, 0.1), 0);
        });
    }
    field("browDown", [](double u, double v, const V&) {
        const double g =
            gauss(u - 0.3, v - 0.38, 0.15, 0.08) + gauss(u + 0.3, v - 0.38, 0.15, 0.08);
        return V(0, -0.005 * g, 0.002 * g);
    });
    for (int side : {1, -1}) {
        field(side > 0 ? "eyeBlink_L" : "eyeBlink_R", [side](double u, double v, const V&) {
            return V(0, 0, 0.006 * gauss(u - side * 0.33, v - 0.22, 0.08, 0.06));
        });
    }
    field("mouthPucker", [](double u, double v, const V& p) {
        const double g = gauss(u, v + 0.42, 0.14, 0.1);
        return V(-0.3 * p.x() * g, 0, 0.012 * g);
    });
    field("cheekPuff", [](double u, double v, const V& p) {
        const double g =
            gauss(u - 0.45, v + 0.25, 0.15, 0.15) + gauss(u + 0.45, v + 0.25, 0.15, 0.15);
        return V(0.1 * p.x() * g, 0, 0.006 * g);
    });
    // Identity: a face 8 % wider, a nose 30 % longer.
    rig.identity_names = {"wide", "nose"};
    rig.identity_deltas.resize(2);
    for (size_t k = 0; k < rig.neutral.size(); ++k) {
        rig.identity_deltas[0].push_back(Eigen::Vector3f(0.08f * rig.neutral[k].x(), 0, 0));
        rig.identity_deltas[1].push_back(
            (surface(uv[k].x(), uv[k].y(), 1.3, 1.0) - rig.neutral[k].cast<double>())
                .cast<float>());
    }
    // Rigid stage: the forehead, nose and cheeks; not the mouth, jaw or eyes.
    for (size_t k = 0; k < uv.size(); ++k) {
        const double u = uv[k].x(), v = uv[k].y();
        const bool mouth = v < -0.25 && std::fabs(u) < 0.6;
        const bool eyes = std::fabs(v - 0.22) < 0.15 && std::fabs(std::fabs(u) - 0.33) < 0.17;
        if (!mouth && !eyes) rig.rigid_vertices.push_back(int(k));
    }
    // Landmarks: the vertices nearest defined points of the neutral, at (u, v) of the surface
    // (u along the subject's left, +x). Rigid ones (not moved by any expression): the eye
    // corners, the nose and the forehead.
    struct Mark {
        double u, v;
        bool rigid;
    };
    std::vector<Mark> marks;
    for (int side : {1, -1}) {
        for (double u : {0.15, 0.30, 0.45})
            marks.push_back({side * u, u == 0.30 ? 0.42 : 0.39, false});
        marks.push_back({side * 0.46, 0.22, true});    // outer eye corner
        marks.push_back({side * 0.20, 0.22, true});    // inner eye corner
        marks.push_back({side * 0.33, 0.29, false});   // upper lid
        marks.push_back({side * 0.33, 0.15, false});   // lower lid
        marks.push_back({side * 0.10, -0.20, true});   // nostril
        marks.push_back({side * 0.22, -0.42, false});  // mouth corner
        marks.push_back({side * 0.11, -0.37, false});  // upper lip
        marks.push_back({side * 0.11, -0.47, false});  // lower lip
        marks.push_back({side * 0.40, -0.65, false});  // jaw
    }
    for (const Mark& m : std::vector<Mark>{{0, 0.60, true},     // forehead
                                           {0, 0.20, true},     // nose bridge
                                           {0, -0.05, true},    // nose tip
                                           {0, -0.22, true},    // nose base
                                           {0, -0.36, false},   // upper lip midpoint
                                           {0, -0.48, false},   // lower lip midpoint
                                           {0, -0.75, false}})  // chin
        marks.push_back(m);
    for (const Mark& m : marks) {
        const Eigen::Vector3f p = surface(m.u, m.v, 1.0, 1.0).cast<float>();
        int best = 0;
        for (int k = 1; k < int(rig.neutral.size()); ++k)
            if ((rig.neutral[size_t(k)] - p).squaredNorm() <
                (rig.neutral[size_t(best)] - p).squaredNorm())
                best = k;
        if (m.rigid) rig.rigid_landmarks.push_back(rig.landmarks());
        rig.landmark_vertices.push_back(best);
    }
    rig.validate();
    return rig;
}

BlendshapeRig read_blendshape_folder(const std::string& directory, double scale) {
    if (!fs::is_directory(directory))
        throw std::runtime_error("model folder '" + directory + "' does not exist");
    if (!(scale > 0)) throw std::runtime_error("model scale must be positive");
    std::string neutral_path;
    for (const char* name : {"neutral.obj", "generic_neutral_mesh.obj"})
        if (fs::exists(fs::path(directory) / name))
            neutral_path = (fs::path(directory) / name).string();
    if (neutral_path.empty())
        throw std::runtime_error("model folder '" + directory +
                                 "' has no neutral.obj (or generic_neutral_mesh.obj)");
    BlendshapeRig rig;
    const ObjData n = read_obj(neutral_path, true);
    if (n.f.empty()) throw std::runtime_error(neutral_path + ": no faces");
    for (const auto& p : n.v) rig.neutral.push_back(p * float(scale));
    rig.triangles = n.f;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(directory))
        if (e.path().extension() == ".obj" && e.path().string() != neutral_path)
            files.push_back(e.path());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
        const ObjData d = read_obj(f.string(), false);
        if (d.v.size() != n.v.size())
            throw std::runtime_error(f.string() + ": " + std::to_string(d.v.size()) +
                                     " vertices, the neutral has " + std::to_string(n.v.size()) +
                                     " (one topology per model folder)");
        std::vector<Eigen::Vector3f> delta(d.v.size());
        for (size_t k = 0; k < d.v.size(); ++k) delta[k] = (d.v[k] - n.v[k]) * float(scale);
        const std::string stem = f.stem().string();
        if (stem.rfind("identity", 0) == 0) {
            rig.identity_names.push_back(stem);
            rig.identity_deltas.push_back(std::move(delta));
        } else {
            rig.names.push_back(stem);
            rig.deltas.push_back(std::move(delta));
        }
    }
    const fs::path indices = fs::path(directory) / "vertex_indices.json";
    if (fs::exists(indices)) {
        std::ifstream in(indices);
        nlohmann::json j;
        try {
            in >> j;
        } catch (const std::exception& e) {
            throw std::runtime_error(indices.string() + ": " + e.what());
        }
        auto take = [&](const char* key, std::vector<int>& out) {
            if (!j.contains(key)) return;
            for (const auto& v : j[key]) {
                const int i = v.get<int>();
                if (i < 0 || i >= int(rig.neutral.size()))
                    throw std::runtime_error(indices.string() + ": " + key + " names vertex " +
                                             std::to_string(i) + " of " +
                                             std::to_string(rig.neutral.size()));
                out.push_back(i);
            }
            std::sort(out.begin(), out.end());
            out.erase(std::unique(out.begin(), out.end()), out.end());
        };
        take("idx_to_fitting_verts", rig.face_vertices);
        take("idx_to_rigid_verts", rig.rigid_vertices);
        // Landmarks keep the file's order (iBUG-68): a landmark file's line k is vertex k.
        try {
            if (j.contains("idx_to_landmark_verts"))
                for (const auto& v : j["idx_to_landmark_verts"]) {
                    const int i = v.get<int>();
                    if (i < 0 || i >= int(rig.neutral.size()))
                        throw std::runtime_error("idx_to_landmark_verts names vertex " +
                                                 std::to_string(i) + " of " +
                                                 std::to_string(rig.neutral.size()));
                    rig.landmark_vertices.push_back(i);
                }
            if (j.contains("idx_to_rigid_landmark_idx"))
                for (const auto& v : j["idx_to_rigid_landmark_idx"]) {
                    const int i = v.get<int>();
                    if (i < 0 || i >= rig.landmarks())
                        throw std::runtime_error("idx_to_rigid_landmark_idx names landmark " +
                                                 std::to_string(i) + " of " +
                                                 std::to_string(rig.landmarks()));
                    rig.rigid_landmarks.push_back(i);
                }
        } catch (const nlohmann::json::exception& e) {
            throw std::runtime_error(indices.string() + ": " + e.what());
        } catch (const std::runtime_error& e) {
            throw std::runtime_error(indices.string() + ": " + e.what());
        }
    }
    const fs::path landmark_list = fs::path(directory) / "landmarks.txt";
    if (rig.landmark_vertices.empty() && fs::exists(landmark_list)) {
        std::ifstream in(landmark_list);
        if (!in) throw std::runtime_error("cannot open '" + landmark_list.string() + "'");
        for_each_content_line(in, [&](const std::string& line, size_t number) {
            std::istringstream s(line);
            long i = -1;
            std::string rest;
            if (!(s >> i) || (s >> rest) || i < 0 || i >= long(rig.neutral.size()))
                throw std::runtime_error(landmark_list.string() + ":" + std::to_string(number) +
                                         ": expected one vertex index in [0, " +
                                         std::to_string(rig.neutral.size()) + "), found `" + line +
                                         "`");
            rig.landmark_vertices.push_back(int(i));
        });
    }
    if (!rig.face_vertices.empty()) {
        // Keep the surface the face lies on: the connected pieces of the mesh that hold face
        // vertices. Separate meshes (ICT's eyeballs, eyelashes, teeth) are dropped: no weight
        // moves them with the lids and lips, so they would only occlude the skin.
        std::vector<int> parent(rig.neutral.size());
        std::iota(parent.begin(), parent.end(), 0);
        std::function<int(int)> root = [&](int a) {
            while (parent[size_t(a)] != a)
                a = parent[size_t(a)] = parent[size_t(parent[size_t(a)])];
            return a;
        };
        for (const auto& t : rig.triangles) {
            parent[size_t(root(t[1]))] = root(t[0]);
            parent[size_t(root(t[2]))] = root(t[0]);
        }
        std::vector<char> keep(rig.neutral.size(), 0);
        for (int v : rig.face_vertices) keep[size_t(root(v))] = 1;
        std::vector<std::array<int, 3>> skin;
        for (const auto& t : rig.triangles)
            if (keep[size_t(root(t[0]))]) skin.push_back(t);
        rig.triangles = std::move(skin);
    }
    rig.source = directory;
    rig.validate();
    return rig;
}

TriMesh face_mesh(const BlendshapeRig& rig, const FaceState& s) {
    const auto shape = rig.shape(s.weights, s.identity);
    TriMesh mesh;
    std::vector<TriMesh::VertexHandle> h;
    h.reserve(shape.size());
    for (const auto& p : shape) {
        const Eigen::Vector3d q = s.pose * (s.scale * p.cast<double>());
        h.push_back(mesh.add_vertex(TriMesh::Point(float(q.x()), float(q.y()), float(q.z()))));
        mesh.set_color(h.back(), TriMesh::Color(224, 186, 160));
    }
    for (const auto& t : rig.triangles)
        add_triangle_keep(mesh, h[size_t(t[0])], h[size_t(t[1])], h[size_t(t[2])]);
    mesh.request_face_normals();
    mesh.update_normals();
    mesh.release_face_normals();
    return mesh;
}

// ---------------------------------------------------------------------------------------------
FaceModel::FaceModel(const BlendshapeRig& rig, std::vector<int> vertices)
    : rig_(&rig), vertices_(std::move(vertices)) {
    rig.validate();
    for (int v : vertices_)
        if (v < 0 || v >= int(rig.neutral.size()))
            throw std::invalid_argument("face model: vertex " + std::to_string(v) + " of " +
                                        std::to_string(rig.neutral.size()));
    // One block for all expression weights and one for the identity: every vertex depends on
    // all of them, and few large blocks make the normal equations' updates dense and fast
    // (58 blocks of 1 cost 4x the time on the ICT model).
    std::vector<int> sizes = {6};
    if (rig.expressions() > 0) sizes.push_back(rig.expressions());
    sizes.push_back(rig.identities() + 1);  // the identity weights and the scale
    layout_ = icp::BlockLayout(sizes);
    x_ = Eigen::VectorXd::Zero(rig.expressions());
    y_ = Eigen::VectorXd::Zero(rig.identities());
    // Area-weighted vertex normals of the neutral.
    std::vector<Eigen::Vector3d> n(rig.neutral.size(), Eigen::Vector3d::Zero());
    for (const auto& t : rig.triangles) {
        const Eigen::Vector3d a = rig.neutral[size_t(t[0])].cast<double>();
        const Eigen::Vector3d f = (rig.neutral[size_t(t[1])].cast<double>() - a)
                                      .cross(rig.neutral[size_t(t[2])].cast<double>() - a);
        for (int c : t) n[size_t(c)] += f;
    }
    for (int v : vertices_) {
        const double len = n[size_t(v)].norm();
        normals_.push_back(
            len > 0 ? Eigen::Vector3d(n[size_t(v)] / len)
                    : Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
    }
    update();
}

void FaceModel::update() {
    local_.resize(vertices_.size());
    current_.resize(vertices_.size());
    for (size_t i = 0; i < vertices_.size(); ++i) {
        const size_t v = size_t(vertices_[i]);
        Eigen::Vector3d p = rig_->neutral[v].cast<double>();
        for (int k = 0; k < x_.size(); ++k)
            if (x_[k] != 0) p += x_[k] * rig_->deltas[size_t(k)][v].cast<double>();
        for (int j = 0; j < y_.size(); ++j)
            if (y_[j] != 0) p += y_[j] * rig_->identity_deltas[size_t(j)][v].cast<double>();
        local_[i] = p;
        current_[i] = R_ * (s_ * p) + t_;
    }
}

void FaceModel::jacobian(size_t i, icp::PointJacobian& J) const {
    const int K = int(x_.size()), I = int(y_.size());
    J.blocks.resize(size_t(layout_.blocks()));
    for (int b = 0; b < layout_.blocks(); ++b) J.blocks[size_t(b)] = b;
    J.J.resize(3, 6 + K + I + 1);
    J.J.block<3, 3>(0, 0) = -icp::skew(current_[i] - t_);
    J.J.block<3, 3>(0, 3).setIdentity();
    const size_t v = size_t(vertices_[i]);
    const Eigen::Matrix3d sR = s_ * R_;
    for (int k = 0; k < K; ++k) J.J.col(6 + k) = sR * rig_->deltas[size_t(k)][v].cast<double>();
    for (int j = 0; j < I; ++j)
        J.J.col(6 + K + j) = sR * rig_->identity_deltas[size_t(j)][v].cast<double>();
    J.J.col(6 + K + I) = R_ * local_[i];
}

void FaceModel::retract(const Eigen::VectorXd& dx) {
    R_ = icp::exp_so3(dx.head<3>()) * R_;
    t_ += dx.segment<3>(3);
    x_ += dx.segment(6, x_.size());
    y_ += dx.segment(6 + x_.size(), y_.size());
    s_ += dx[6 + x_.size() + y_.size()];
    update();
}

std::vector<double> FaceModel::state() const {
    std::vector<double> s;
    for (int i = 0; i < 9; ++i) s.push_back(R_(i / 3, i % 3));
    for (int i = 0; i < 3; ++i) s.push_back(t_[i]);
    for (int k = 0; k < x_.size(); ++k) s.push_back(x_[k]);
    for (int j = 0; j < y_.size(); ++j) s.push_back(y_[j]);
    s.push_back(s_);
    return s;
}

void FaceModel::set_state(const std::vector<double>& s) {
    for (int i = 0; i < 9; ++i) R_(i / 3, i % 3) = s[size_t(i)];
    for (int i = 0; i < 3; ++i) t_[i] = s[size_t(9 + i)];
    for (int k = 0; k < x_.size(); ++k) x_[k] = s[size_t(12 + k)];
    for (int j = 0; j < y_.size(); ++j) y_[j] = s[size_t(12 + x_.size() + j)];
    s_ = s[size_t(12 + x_.size() + y_.size())];
    update();
}

Eigen::VectorXd FaceModel::value() const {
    Eigen::VectorXd v = Eigen::VectorXd::Zero(dim());
    v.segment(6, x_.size()) = x_;
    v.segment(6 + x_.size(), y_.size()) = y_;
    v[scale_parameter()] = s_;
    return v;
}

Eigen::VectorXd FaceModel::lower() const {
    Eigen::VectorXd v = Eigen::VectorXd::Constant(dim(), -std::numeric_limits<double>::infinity());
    v.segment(6, x_.size()) = freeze_expressions_ ? x_ : Eigen::VectorXd::Zero(x_.size());
    v.segment(6 + x_.size(), y_.size()) =
        freeze_identity_ ? y_ : Eigen::VectorXd::Constant(y_.size(), -3.0);
    v[scale_parameter()] = freeze_scale_ ? s_ : 0.75;
    if (freeze_pose_) v.head<6>().setZero();  // value() is 0 there: the step is pinned
    return v;
}

Eigen::VectorXd FaceModel::upper() const {
    Eigen::VectorXd v = Eigen::VectorXd::Constant(dim(), std::numeric_limits<double>::infinity());
    v.segment(6, x_.size()) = freeze_expressions_ ? x_ : Eigen::VectorXd::Ones(x_.size());
    v.segment(6 + x_.size(), y_.size()) =
        freeze_identity_ ? y_ : Eigen::VectorXd::Constant(y_.size(), 3.0);
    v[scale_parameter()] = freeze_scale_ ? s_ : 1.0 / 0.75;
    if (freeze_pose_) v.head<6>().setZero();
    return v;
}

double FaceModel::step_size(const Eigen::VectorXd& dx) const {
    double s = std::max(dx.head<3>().lpNorm<Eigen::Infinity>(),
                        dx.segment<3>(3).lpNorm<Eigen::Infinity>() / 0.01);
    if (dx.size() > 6) s = std::max(s, dx.tail(dx.size() - 6).lpNorm<Eigen::Infinity>());
    return s;
}

void FaceModel::set(const FaceState& s) {
    R_ = s.pose.linear();
    t_ = s.pose.translation();
    x_ = s.weights.size() == x_.size() ? s.weights : Eigen::VectorXd::Zero(x_.size());
    y_ = s.identity.size() == y_.size() ? s.identity : Eigen::VectorXd::Zero(y_.size());
    s_ = s.scale;
    update();
}

FaceState FaceModel::get() const {
    FaceState s;
    s.pose.linear() = R_;
    s.pose.translation() = t_;
    s.weights = x_;
    s.identity = y_;
    s.scale = s_;
    return s;
}

std::vector<int> FaceModel::expression_parameters() const {
    std::vector<int> p;
    for (int k = 0; k < x_.size(); ++k) p.push_back(6 + k);
    return p;
}

}  // namespace vscan::face
