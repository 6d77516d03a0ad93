#include "trackers/hand/hand_model.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>

#include "icp/kabsch.hpp"
#include "icp/se3.hpp"

namespace vscan::hand {
namespace {

Eigen::Matrix3d rot_x(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()).matrix(); }
Eigen::Matrix3d rot_z(double a) { return Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).matrix(); }

Eigen::Isometry3d make_frame(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = R;
    T.translation() = t;
    return T;
}

/// The bone's rotation D(theta) for its angles.
Eigen::Matrix3d dof_rotation(const HandGeometry::Bone& b, const HandPose& pose) {
    if (b.angles == 2)
        return rot_z(pose.angles[b.first_angle]) * rot_x(pose.angles[b.first_angle + 1]);
    if (b.angles == 1) return rot_x(pose.angles[b.first_angle]);
    return Eigen::Matrix3d::Identity();
}

std::vector<Eigen::Isometry3d> forward(const HandGeometry& g, const HandPose& pose) {
    std::vector<Eigen::Isometry3d> frames(g.bones.size());
    const Eigen::Isometry3d wrist = make_frame(pose.R, pose.t);
    for (size_t j = 0; j < g.bones.size(); ++j) {
        const auto& b = g.bones[j];
        const Eigen::Isometry3d& parent = b.parent < 0 ? wrist : frames[size_t(b.parent)];
        frames[j] = parent * b.rest * make_frame(dof_rotation(b, pose), Eigen::Vector3d::Zero());
    }
    return frames;
}

/// Closest point of segment [a, b] to q.
Eigen::Vector3d closest_on_segment(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                   const Eigen::Vector3d& q) {
    const Eigen::Vector3d d = b - a;
    const double l2 = d.squaredNorm();
    const double s = l2 > 0 ? std::clamp((q - a).dot(d) / l2, 0.0, 1.0) : 0.0;
    return a + s * d;
}

Eigen::Vector3d any_perpendicular(const Eigen::Vector3d& u) {
    const Eigen::Vector3d v =
        std::fabs(u.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    return u.cross(v).normalized();
}

/// A skin-coloured vertex at p with normal n (world frame), recorded as moving with `bone`.
TriMesh::VertexHandle add_skin_vertex(TriMesh& mesh, const Eigen::Vector3d& p,
                                      const Eigen::Vector3d& n, std::vector<int>* vertex_bone,
                                      int bone) {
    const auto h = mesh.add_vertex(TriMesh::Point(float(p.x()), float(p.y()), float(p.z())));
    mesh.set_normal(h, TriMesh::Normal(float(n.x()), float(n.y()), float(n.z())));
    mesh.set_color(h, TriMesh::Color(222, 180, 150));
    if (vertex_bone) vertex_bone->push_back(bone);
    return h;
}

/// Adds the tessellated sphere-swept pill from (a, ra) to (b, rb) to the mesh; `frame` places it.
void add_pill(TriMesh& mesh, const Eigen::Isometry3d& frame, const Eigen::Vector3d& a,
              const Eigen::Vector3d& b, double ra, double rb, int detail,
              std::vector<int>* vertex_bone, int bone) {
    const double L = (b - a).norm();
    Eigen::Vector3d u = L > 0 ? Eigen::Vector3d((b - a) / L) : Eigen::Vector3d::UnitY();
    const Eigen::Vector3d e1 = any_perpendicular(u), e2 = u.cross(e1);
    const double alpha = L > 0 ? std::asin(std::clamp((ra - rb) / L, -0.99, 0.99)) : 0.0;
    const int around = 12 * detail, cap = 4 * detail;
    // Rings by the latitude of the normal: cap a from -pi/2 to alpha, cap b from alpha to pi/2.
    std::vector<std::pair<double, int>> rings;  // (latitude, 0 = sphere a / 1 = sphere b)
    for (int i = 0; i <= cap; ++i)
        rings.emplace_back(-M_PI / 2 + (alpha + M_PI / 2) * double(i) / cap, 0);
    for (int i = 0; i <= cap; ++i)
        rings.emplace_back(alpha + (M_PI / 2 - alpha) * double(i) / cap, 1);
    std::vector<TriMesh::VertexHandle> v;
    for (const auto& [lat, which] : rings)
        for (int k = 0; k < around; ++k) {
            const double phi = 2 * M_PI * k / around;
            const Eigen::Vector3d n =
                u * std::sin(lat) + std::cos(lat) * (std::cos(phi) * e1 + std::sin(phi) * e2);
            const Eigen::Vector3d p =
                which == 0 ? Eigen::Vector3d(a + ra * n) : Eigen::Vector3d(b + rb * n);
            v.push_back(add_skin_vertex(mesh, frame * p, frame.linear() * n, vertex_bone, bone));
        }
    const int nr = int(rings.size());
    for (int r = 0; r + 1 < nr; ++r)
        for (int k = 0; k < around; ++k) {
            const int k1 = (k + 1) % around;
            const auto a0 = v[size_t(r * around + k)], a1 = v[size_t(r * around + k1)];
            const auto b0 = v[size_t((r + 1) * around + k)], b1 = v[size_t((r + 1) * around + k1)];
            // Outward winding: latitude grows along u, phi turns from e1 to e2 (u = e1 x e2).
            add_triangle_keep(mesh, a0, a1, b1);
            add_triangle_keep(mesh, a0, b1, b0);
        }
}

void add_quad_face(TriMesh& mesh, const Eigen::Isometry3d& frame,
                   const std::array<Eigen::Vector3d, 4>& c, const Eigen::Vector3d& offset,
                   const Eigen::Vector3d& normal, bool flip, int detail,
                   std::vector<int>* vertex_bone, int bone) {
    const int n = 6 * detail;
    std::vector<TriMesh::VertexHandle> v;
    for (int j = 0; j <= n; ++j)
        for (int i = 0; i <= n; ++i) {
            const double s = double(i) / n, t = double(j) / n;
            const Eigen::Vector3d p =
                (1 - t) * ((1 - s) * c[0] + s * c[1]) + t * ((1 - s) * c[3] + s * c[2]) + offset;
            v.push_back(
                add_skin_vertex(mesh, frame * p, frame.linear() * normal, vertex_bone, bone));
        }
    for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
            const auto a = v[size_t(j * (n + 1) + i)], b = v[size_t(j * (n + 1) + i + 1)];
            const auto c2 = v[size_t((j + 1) * (n + 1) + i + 1)],
                       d = v[size_t((j + 1) * (n + 1) + i)];
            if (flip) {
                add_triangle_keep(mesh, a, c2, b);
                add_triangle_keep(mesh, a, d, c2);
            } else {
                add_triangle_keep(mesh, a, b, c2);
                add_triangle_keep(mesh, a, c2, d);
            }
        }
}

Eigen::Vector3d plate_normal(const Primitive& p) {
    return (p.corners[1] - p.corners[0]).cross(p.corners[3] - p.corners[0]).normalized();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
const std::array<std::string, kFingers>& finger_names() {
    static const std::array<std::string, kFingers> names = {"thumb", "index", "middle", "ring",
                                                            "pinky"};
    return names;
}

const std::array<std::string, kPoseDim>& parameter_names() {
    static const std::array<std::string, kPoseDim> names = [] {
        std::array<std::string, kPoseDim> n;
        const char* rigid[6] = {"tx", "ty", "tz", "rx", "ry", "rz"};
        for (int i = 0; i < 6; ++i) n[size_t(i)] = rigid[i];
        const char* dof[4] = {"abduction", "flexion1", "flexion2", "flexion3"};
        for (int f = 0; f < kFingers; ++f)
            for (int k = 0; k < 4; ++k)
                n[size_t(6 + 4 * f + k)] = finger_names()[size_t(f)] + "_" + dof[k];
        return n;
    }();
    return names;
}

const std::array<std::string, kJointCount>& joint_names() {
    static const std::array<std::string, kJointCount> names = [] {
        std::array<std::string, kJointCount> n;
        n[0] = "wrist";
        const char* joint[4] = {"1", "2", "3", "_tip"};
        for (int f = 0; f < kFingers; ++f)
            for (int k = 0; k < 4; ++k)
                n[size_t(1 + 4 * f + k)] = finger_names()[size_t(f)] + joint[k];
        return n;
    }();
    return names;
}

Eigen::Matrix<double, kPoseDim, 1> HandPose::parameters() const {
    Eigen::Matrix<double, kPoseDim, 1> p;
    p.head<3>() = t;
    // Eigen gives rx in [0, pi]; the equivalent triple (rx - pi, pi - ry, rz - pi) has the
    // other sign of rx. Keep the one with |ry| <= pi/2 so that small rotations read small.
    Eigen::Vector3d e = R.eulerAngles(0, 1, 2);
    auto wrap = [](double a) { return std::remainder(a, 2 * M_PI); };
    if (std::fabs(wrap(e.y())) > M_PI / 2)
        e = Eigen::Vector3d(e.x() - M_PI, M_PI - e.y(), e.z() - M_PI);
    p.segment<3>(3) = Eigen::Vector3d(wrap(e.x()), wrap(e.y()), wrap(e.z()));
    p.tail<kAngles>() = angles;
    return p;
}

HandPose HandPose::from_parameters(const Eigen::Matrix<double, kPoseDim, 1>& p) {
    HandPose pose;
    pose.t = p.head<3>();
    pose.R = (Eigen::AngleAxisd(p[3], Eigen::Vector3d::UnitX()) *
              Eigen::AngleAxisd(p[4], Eigen::Vector3d::UnitY()) *
              Eigen::AngleAxisd(p[5], Eigen::Vector3d::UnitZ()))
                 .matrix();
    pose.angles = p.tail<kAngles>();
    return pose;
}

// ---------------------------------------------------------------------------------------------
int HandGeometry::bone(Finger f, int joint) const {
    for (size_t j = 0; j < bones.size(); ++j)
        if (bones[j].finger == int(f) && bones[j].joint == joint) return int(j);
    throw std::out_of_range("hand geometry has no " + finger_names()[size_t(f)] + " joint " +
                            std::to_string(joint));
}

HandGeometry HandGeometry::scaled(double s) const {
    HandGeometry g = *this;
    for (auto& b : g.bones) b.rest.translation() *= s;
    for (auto& p : g.primitives) {
        p.a *= s;
        p.b *= s;
        p.ra *= s;
        p.rb *= s;
        for (auto& c : p.corners) c *= s;
    }
    return g;
}

void HandGeometry::validate() const {
    if (bones.empty() || bones[0].parent != -1 || bones[0].finger != -1)
        throw std::invalid_argument("hand geometry: bone 0 must be the palm, without a parent");
    std::vector<int> seen(size_t(kAngles), 0);
    for (size_t j = 1; j < bones.size(); ++j) {
        const auto& b = bones[j];
        if (b.parent < 0 || b.parent >= int(j))
            throw std::invalid_argument("hand geometry: bone " + b.name + " has a bad parent");
        for (int k = 0; k < b.angles; ++k) {
            if (b.first_angle + k < 0 || b.first_angle + k >= kAngles)
                throw std::invalid_argument("hand geometry: bone " + b.name + " has a bad angle");
            ++seen[size_t(b.first_angle + k)];
        }
    }
    for (int i = 0; i < kAngles; ++i)
        if (seen[size_t(i)] != 1)
            throw std::invalid_argument("hand geometry: angle " + parameter_names()[size_t(6 + i)] +
                                        " is not driven by exactly one bone");
    for (int f = 0; f < kFingers; ++f)
        for (int k = 1; k <= 4; ++k) (void)bone(Finger(f), k);
    for (const auto& p : primitives) {
        if (p.bone < 0 || p.bone >= int(bones.size()))
            throw std::invalid_argument("hand geometry: primitive on a missing bone");
        if (p.plate &&
            !((p.corners[1] - p.corners[0]).cross(p.corners[3] - p.corners[0]).norm() > 1e-12))
            throw std::invalid_argument(
                "hand geometry: the palm plate is degenerate (its corners are collinear)");
        if (!(p.ra > 0) || (!p.plate && !(p.rb > 0)))
            throw std::invalid_argument("hand geometry: primitive radius must be positive");
        if (!p.plate && (p.b - p.a).norm() <= std::fabs(p.ra - p.rb))
            throw std::invalid_argument("hand geometry: the pill on bone " +
                                        bones[size_t(p.bone)].name +
                                        " is shorter than its radii differ (one sphere holds "
                                        "the other)");
    }
    if ((lower.array() > upper.array()).any())
        throw std::invalid_argument("hand geometry: a lower joint limit exceeds the upper one");
}

namespace {

/// The built-in limits (radians): they cover fingerfist.mat's 6000 postures with a margin.
void set_default_limits(HandGeometry& g) {
    for (int f = 0; f < kFingers; ++f) {
        const int o = 4 * f;
        if (f == 0) {
            g.lower.segment<4>(o) << -0.45, -1.0, -0.8, -1.5;
            g.upper.segment<4>(o) << 0.9, 0.6, 0.9, 0.7;
        } else {
            g.lower.segment<4>(o) << -0.5, -1.6, -2.3, -2.0;
            g.upper.segment<4>(o) << 0.75, 0.45, 0.45, 0.45;
        }
    }
}

/// Adds a finger: bones 1..3 with pills between consecutive joints, tip frame 4.
void add_finger(HandGeometry& g, int finger, const Eigen::Isometry3d& base,
                const std::array<double, 3>& lengths, const std::array<double, 4>& radii) {
    int parent = 0;
    for (int k = 1; k <= 4; ++k) {
        HandGeometry::Bone b;
        b.name = finger_names()[size_t(finger)] + std::to_string(k);
        b.parent = parent;
        b.finger = finger;
        b.joint = k;
        b.rest = k == 1 ? base
                        : make_frame(Eigen::Matrix3d::Identity(),
                                     Eigen::Vector3d(0, lengths[size_t(k - 2)], 0));
        b.first_angle = k == 1 ? 4 * finger : k <= 3 ? 4 * finger + k : -1;
        b.angles = k == 1 ? 2 : k <= 3 ? 1 : 0;
        g.bones.push_back(b);
        parent = int(g.bones.size()) - 1;
        if (k <= 3) {
            Primitive p;
            p.bone = parent;
            p.finger = finger;
            p.a = Eigen::Vector3d::Zero();
            p.b = Eigen::Vector3d(0, lengths[size_t(k - 1)], 0);
            p.ra = radii[size_t(k - 1)];
            p.rb = radii[size_t(k)];
            g.primitives.push_back(p);
        }
    }
}

/// Thumb base frame: bone axis (y) along `dir`, flexion (negative about x) bending towards `bend`.
Eigen::Matrix3d thumb_rotation(const Eigen::Vector3d& dir, const Eigen::Vector3d& bend) {
    const Eigen::Vector3d y = dir.normalized();
    const Eigen::Vector3d z = -(bend - bend.dot(y) * y).normalized();
    Eigen::Matrix3d R;
    R.col(0) = y.cross(z);
    R.col(1) = y;
    R.col(2) = z;
    return R;
}

}  // namespace

HandGeometry default_hand() {
    HandGeometry g;
    const double mm = 1e-3;
    HandGeometry::Bone palm;
    palm.name = "palm";
    g.bones.push_back(palm);
    // Palm: a plate 24 mm thick, 60 mm wide at the wrist and 80 mm at the knuckles.
    Primitive plate;
    plate.bone = 0;
    plate.plate = true;
    plate.ra = 12 * mm;
    plate.corners = {Eigen::Vector3d(-18, 8, 0) * mm, Eigen::Vector3d(18, 8, 0) * mm,
                     Eigen::Vector3d(28, 84, 0) * mm, Eigen::Vector3d(-28, 84, 0) * mm};
    g.primitives.push_back(plate);
    // Thumb: its metacarpal leaves the palm near the wrist, pointing out and forward.
    add_finger(g, 0,
               make_frame(thumb_rotation({0.72, 0.6, -0.35}, {-0.6, 0.15, -0.8}),
                          Eigen::Vector3d(22, 18, -8) * mm),
               {44 * mm, 32 * mm, 26 * mm}, {13 * mm, 10.5 * mm, 9 * mm, 7.8 * mm});
    // Fingers, slightly splayed (a positive angle about z turns a finger towards the pinky).
    add_finger(g, 1, make_frame(rot_z(-0.10), Eigen::Vector3d(27, 90, 0) * mm),
               {42 * mm, 25 * mm, 19 * mm}, {9 * mm, 8.2 * mm, 7.4 * mm, 6.6 * mm});
    add_finger(g, 2, make_frame(rot_z(0.0), Eigen::Vector3d(8, 94, 0) * mm),
               {46 * mm, 28 * mm, 20 * mm}, {9.2 * mm, 8.4 * mm, 7.6 * mm, 6.8 * mm});
    add_finger(g, 3, make_frame(rot_z(0.08), Eigen::Vector3d(-11, 90, 0) * mm),
               {43 * mm, 27 * mm, 20 * mm}, {8.8 * mm, 8 * mm, 7.2 * mm, 6.4 * mm});
    add_finger(g, 4, make_frame(rot_z(0.18), Eigen::Vector3d(-28, 82, 0) * mm),
               {34 * mm, 20 * mm, 18 * mm}, {8 * mm, 7.2 * mm, 6.5 * mm, 5.9 * mm});
    set_default_limits(g);
    g.validate();
    return g;
}

HandGeometry read_htrack_calibration(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error(path + ": cannot open the hand calibration");
    struct Joint {
        std::string parent;
        Eigen::Matrix4d T;
        size_t line;
    };
    std::map<std::string, Joint> joints;
    std::vector<std::string> order;
    std::map<int, std::array<double, 4>> radii;
    std::string line;
    size_t number = 0;
    bool skeleton = true;
    auto fail = [&](const std::string& what) {
        throw std::runtime_error(path + ":" + std::to_string(number) + ": " + what);
    };
    while (std::getline(in, line)) {
        ++number;
        if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
        std::istringstream s(line);
        if (skeleton) {
            std::string name, parent;
            s >> name;
            if (name == "end_of_skeleton") {
                skeleton = false;
                continue;
            }
            s >> parent;
            Joint j;
            j.parent = parent;
            j.line = number;
            for (int r = 0; r < 4; ++r)
                for (int c = 0; c < 4; ++c)
                    if (!(s >> j.T(r, c))) fail("expected `name parent` and 16 numbers");
            std::string extra;
            if (s >> extra) fail("unexpected `" + extra + "` after the 4x4 transform");
            if (!j.T.allFinite()) fail("transform is not finite");
            // The 16 numbers are the matrix column after column (the translation comes last).
            j.T.transposeInPlace();
            if (j.T.row(3) != Eigen::RowVector4d(0, 0, 0, 1))
                fail(
                    "the transform's last row must be 0 0 0 1 (translation in the last four "
                    "numbers)");
            if (joints.count(name)) fail("joint " + name + " defined twice");
            joints[name] = j;
            order.push_back(name);
        } else {
            int index;
            std::array<double, 4> r;
            if (!(s >> index >> r[0] >> r[1] >> r[2] >> r[3]))
                fail("expected `segment r1 r2 r3 r4`");
            for (double v : r)
                if (!(v > 0) || !std::isfinite(v)) fail("radii must be positive");
            radii[index] = r;
        }
    }
    if (skeleton) throw std::runtime_error(path + ": no end_of_skeleton line");
    auto need = [&](const std::string& name) -> const Joint& {
        auto it = joints.find(name);
        if (it == joints.end()) throw std::runtime_error(path + ": joint " + name + " is missing");
        return it->second;
    };
    // The scale joint holds a uniform scale; it is folded into every length below it.
    const Joint& scale_joint = need("scale");
    const double scale = scale_joint.T.block<3, 1>(0, 0).norm();
    if (!(scale > 0)) {
        number = scale_joint.line;
        fail("scale must be positive");
    }
    const double unit = 1e-3 * scale;  // calibration millimetres -> metres
    auto rest_of = [&](const Joint& j) {
        const Eigen::Matrix3d R = icp::closest_rotation(j.T.block<3, 3>(0, 0));
        return make_frame(R, j.T.block<3, 1>(0, 3) * unit);
    };
    HandGeometry g;
    HandGeometry::Bone palm;
    palm.name = "palm";
    g.bones.push_back(palm);
    (void)need("Hand");
    // htrack's names for our fingers; its radius rows follow the order of the fingers in the file.
    const std::array<std::string, kFingers> names = {"HandThumb", "HandIndex", "HandMiddle",
                                                     "HandRing", "HandPinky"};
    std::vector<std::pair<size_t, int>> file_order;
    for (int f = 0; f < kFingers; ++f) {
        const auto it = std::find(order.begin(), order.end(), names[size_t(f)] + "1");
        if (it == order.end())
            throw std::runtime_error(path + ": joint " + names[size_t(f)] + "1 is missing");
        file_order.emplace_back(size_t(it - order.begin()), f);
    }
    std::sort(file_order.begin(), file_order.end());
    std::array<int, kFingers> row{};
    for (size_t k = 0; k < file_order.size(); ++k)
        row[size_t(file_order[k].second)] = 1 + 3 * int(k);
    auto radius_row = [&](int index) {
        auto it = radii.find(index);
        if (it == radii.end())
            throw std::runtime_error(path + ": radius row " + std::to_string(index) +
                                     " is missing");
        return it->second;
    };
    for (int f = 0; f < kFingers; ++f) {
        const std::string base = names[size_t(f)];
        for (int k = 1; k <= 4; ++k) {
            const Joint& j = need(base + std::to_string(k));
            const std::string expect = k == 1 ? "Hand" : base + std::to_string(k - 1);
            if (j.parent != expect) {
                number = j.line;
                fail("joint " + base + std::to_string(k) + " must have parent " + expect);
            }
        }
        std::array<double, 3> lengths;
        for (int k = 0; k < 3; ++k)
            lengths[size_t(k)] =
                need(base + std::to_string(k + 2)).T.block<3, 1>(0, 3).norm() * unit;
        std::array<double, 4> r;
        for (int k = 0; k < 3; ++k) r[size_t(k)] = radius_row(row[size_t(f)] + k)[0] * unit;
        r[3] = radius_row(row[size_t(f)] + 2)[1] * unit;
        add_finger(g, f, rest_of(need(base + "1")), lengths, r);
        // Keep the file's own rest rotations of joints 2-4 (add_finger puts them along y).
        for (int k = 2; k <= 4; ++k)
            g.bones[size_t(g.bone(Finger(f), k))].rest = rest_of(need(base + std::to_string(k)));
        for (auto& p : g.primitives)
            if (p.finger == f && !p.plate) {
                const int joint = g.bones[size_t(p.bone)].joint;
                p.b = g.bones[size_t(g.bone(Finger(f), joint + 1))].rest.translation();
            }
    }
    // Palm: row 0 gives half-widths at the wrist and at the knuckles and the half-thickness.
    const auto pr = radius_row(0);
    double top = 0;
    for (int f = 1; f < kFingers; ++f)
        top = std::max(top, g.bones[size_t(g.bone(Finger(f), 1))].rest.translation().y());
    const double thick = pr[2] * unit;
    Primitive plate;
    plate.bone = 0;
    plate.plate = true;
    plate.ra = thick;
    const double wb = std::max(pr[0] * unit - thick, 0.3 * pr[0] * unit);
    const double wt = std::max(pr[1] * unit - thick, 0.3 * pr[1] * unit);
    plate.corners = {Eigen::Vector3d(-wb, 0.1 * top, 0), Eigen::Vector3d(wb, 0.1 * top, 0),
                     Eigen::Vector3d(wt, top, 0), Eigen::Vector3d(-wt, top, 0)};
    g.primitives.insert(g.primitives.begin(), plate);
    set_default_limits(g);
    g.source = path;
    try {
        g.validate();
    } catch (const std::invalid_argument& e) {
        throw std::runtime_error(path + ": " + e.what());
    }
    return g;
}

std::vector<Eigen::Vector3d> joint_positions(const HandGeometry& geometry, const HandPose& pose) {
    const auto frames = forward(geometry, pose);
    std::vector<Eigen::Vector3d> out(static_cast<size_t>(kJointCount));
    out[0] = frames[0].translation();
    for (int f = 0; f < kFingers; ++f)
        for (int k = 1; k <= 4; ++k)
            out[size_t(1 + 4 * f + k - 1)] =
                frames[size_t(geometry.bone(Finger(f), k))].translation();
    return out;
}

TriMesh hand_mesh(const HandGeometry& geometry, const HandPose& pose, std::vector<int>* vertex_bone,
                  int detail) {
    const auto frames = forward(geometry, pose);
    TriMesh mesh;
    if (vertex_bone) vertex_bone->clear();
    detail = std::max(detail, 1);
    for (const auto& p : geometry.primitives) {
        const auto& F = frames[size_t(p.bone)];
        if (!p.plate) {
            add_pill(mesh, F, p.a, p.b, p.ra, p.rb, detail, vertex_bone, p.bone);
            continue;
        }
        const Eigen::Vector3d n = plate_normal(p);
        add_quad_face(mesh, F, p.corners, p.ra * n, n, false, detail, vertex_bone, p.bone);
        add_quad_face(mesh, F, p.corners, -p.ra * n, -n, true, detail, vertex_bone, p.bone);
        for (int e = 0; e < 4; ++e)
            add_pill(mesh, F, p.corners[size_t(e)], p.corners[size_t((e + 1) % 4)], p.ra, p.ra,
                     detail, vertex_bone, p.bone);
    }
    return mesh;
}

double closest_on_primitive(const Primitive& p, const Eigen::Vector3d& q, Eigen::Vector3d& point,
                            Eigen::Vector3d& normal) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    double r = 0;
    Eigen::Vector3d fallback = Eigen::Vector3d::UnitZ();
    if (!p.plate) {
        const Eigen::Vector3d d = p.b - p.a;
        const double L = d.norm();
        const Eigen::Vector3d u = d / L;
        const double k = (p.rb - p.ra) / L;
        const double t = (q - p.a).dot(u);
        const double h = (q - p.a - t * u).norm();
        // Minimises |q - c(s)| - r(s) over the axis: s = t + k h / sqrt(1 - k^2), clamped.
        const double s = std::clamp(t + k * h / std::sqrt(1 - k * k), 0.0, L);
        c = p.a + s * u;
        r = p.ra + k * s;
        fallback = any_perpendicular(u);
    } else {
        const Eigen::Vector3d n = plate_normal(p);
        const Eigen::Vector3d qp = q - (q - p.corners[0]).dot(n) * n;
        bool inside = true;
        for (int e = 0; e < 4 && inside; ++e) {
            const Eigen::Vector3d& a = p.corners[size_t(e)];
            const Eigen::Vector3d& b = p.corners[size_t((e + 1) % 4)];
            inside = (b - a).cross(qp - a).dot(n) >= 0;
        }
        if (inside) {
            c = qp;
        } else {
            double best = std::numeric_limits<double>::infinity();
            for (int e = 0; e < 4; ++e) {
                const Eigen::Vector3d x =
                    closest_on_segment(p.corners[size_t(e)], p.corners[size_t((e + 1) % 4)], qp);
                const double d2 = (x - qp).squaredNorm();
                if (d2 < best) best = d2, c = x;
            }
        }
        r = p.ra;
        fallback = (q - p.corners[0]).dot(n) >= 0 ? n : Eigen::Vector3d(-n);
    }
    const Eigen::Vector3d v = q - c;
    const double len = v.norm();
    normal = len > 1e-12 ? Eigen::Vector3d(v / len) : fallback;
    point = c + r * normal;
    return len - r;
}

// ---------------------------------------------------------------------------------------------
HandModel::HandModel(HandGeometry geometry, double sample_spacing)
    : geometry_(std::move(geometry)) {
    geometry_.validate();
    std::vector<int> sizes = {6};
    for (int i = 0; i < kAngles; ++i) sizes.push_back(1);
    layout_ = icp::BlockLayout(sizes);
    bone_blocks_.resize(geometry_.bones.size());
    for (size_t j = 0; j < geometry_.bones.size(); ++j) {
        std::vector<int> blocks;
        for (int b = int(j); b >= 0; b = geometry_.bones[size_t(b)].parent) {
            const auto& bone = geometry_.bones[size_t(b)];
            for (int k = 0; k < bone.angles; ++k) blocks.push_back(1 + bone.first_angle + k);
        }
        blocks.push_back(0);
        std::sort(blocks.begin(), blocks.end());
        bone_blocks_[j] = blocks;
    }
    update_frames();
    // Surface samples: vertices of the rest-pose tessellation at about `sample_spacing`, less
    // those buried inside another primitive (they could never be on the silhouette).
    const double extent = 0.19;  // a hand's length, metres
    const int detail =
        std::clamp(int(std::lround(0.02 / std::max(sample_spacing, 1e-3) * 0.6)), 1, 4);
    (void)extent;
    std::vector<int> bones;
    const HandPose rest;
    const TriMesh mesh = hand_mesh(geometry_, rest, &bones, detail);
    const auto frames = forward(geometry_, rest);
    std::vector<Eigen::Vector3d> kept;
    const double grid = sample_spacing;
    for (auto v : mesh.vertices()) {
        const auto& pt = mesh.point(v);
        const Eigen::Vector3d p(pt[0], pt[1], pt[2]);
        bool buried = false;
        for (const auto& prim : geometry_.primitives) {
            Eigen::Vector3d x, n;
            if (closest_on_primitive(prim, frames[size_t(prim.bone)].inverse() * p, x, n) < -1e-3) {
                buried = true;
                break;
            }
        }
        if (buried) continue;
        bool near = false;  // thin out the poles and seams to about the spacing
        for (const auto& k : kept)
            if ((k - p).squaredNorm() < 0.25 * grid * grid) {
                near = true;
                break;
            }
        if (near) continue;
        kept.push_back(p);
        const auto& nn = mesh.normal(v);
        const int b = bones[size_t(v.idx())];
        const Eigen::Isometry3d inv = frames[size_t(b)].inverse();
        samples_.push_back({b, inv * p, inv.linear() * Eigen::Vector3d(nn[0], nn[1], nn[2])});
    }
}

void HandModel::update_frames() { frames_ = forward(geometry_, pose_); }

void HandModel::set_pose(const HandPose& pose) {
    pose_ = pose;
    update_frames();
}

Eigen::Vector3d HandModel::point(size_t i) const {
    return frames_[size_t(samples_[i].bone)] * samples_[i].local;
}

Eigen::Vector3d HandModel::normal(size_t i) const {
    return frames_[size_t(samples_[i].bone)].linear() * samples_[i].normal;
}

void HandModel::jacobian(size_t i, icp::PointJacobian& J) const {
    point_jacobian(samples_[i].bone, point(i), J);
}

void HandModel::point_jacobian(int bone, const Eigen::Vector3d& p, icp::PointJacobian& J) const {
    const auto& blocks = bone_blocks_[size_t(bone)];
    J.blocks = blocks;
    J.J.resize(3, 6 + int(blocks.size()) - 1);
    J.J.block<3, 3>(0, 0) = -icp::skew(p - pose_.t);
    J.J.block<3, 3>(0, 3).setIdentity();
    int col = 6;
    for (size_t k = 1; k < blocks.size(); ++k, ++col) {
        const int angle = blocks[k] - 1;
        // The bone that drives this angle, and which of its angles it is.
        int b = bone;
        while (
            !(geometry_.bones[size_t(b)].angles > 0 &&
              angle >= geometry_.bones[size_t(b)].first_angle &&
              angle < geometry_.bones[size_t(b)].first_angle + geometry_.bones[size_t(b)].angles))
            b = geometry_.bones[size_t(b)].parent;
        const auto& bn = geometry_.bones[size_t(b)];
        const Eigen::Isometry3d& F = frames_[size_t(b)];
        Eigen::Vector3d axis;
        if (bn.angles == 2 && angle == bn.first_angle)
            axis = F.linear() * rot_x(pose_.angles[bn.first_angle + 1]).transpose() *
                   Eigen::Vector3d::UnitZ();
        else
            axis = F.linear() * Eigen::Vector3d::UnitX();
        J.J.col(col) = axis.cross(p - F.translation());
    }
}

bool HandModel::closest_on_surface(const Eigen::Vector3d& query, icp::SurfacePoint& at,
                                   Eigen::Vector3d& point, Eigen::Vector3d& normal) const {
    double best = std::numeric_limits<double>::infinity();
    for (const auto& p : geometry_.primitives) {
        const Eigen::Isometry3d& F = frames_[size_t(p.bone)];
        const Eigen::Vector3d q = F.linear().transpose() * (query - F.translation());
        Eigen::Vector3d x, n;
        const double d = closest_on_primitive(p, q, x, n);
        if (d < best) {
            best = d;
            at.element = p.bone;
            at.local = x;
            point = F * x;
            normal = F.linear() * n;
        }
    }
    return std::isfinite(best);
}

double HandModel::distance(const Eigen::Vector3d& query) const {
    icp::SurfacePoint at;
    Eigen::Vector3d x, n;
    if (!closest_on_surface(query, at, x, n)) return std::numeric_limits<double>::infinity();
    const double d = (query - x).norm();
    return n.dot(query - x) >= 0 ? d : -d;
}

Eigen::Vector3d HandModel::surface_point(const icp::SurfacePoint& at) const {
    return frames_[size_t(at.element)] * at.local;
}

void HandModel::surface_jacobian(const icp::SurfacePoint& at, icp::PointJacobian& J) const {
    point_jacobian(at.element, surface_point(at), J);
}

void HandModel::retract(const Eigen::VectorXd& dx) {
    pose_.R = icp::exp_so3(dx.head<3>()) * pose_.R;
    pose_.t += dx.segment<3>(3);
    pose_.angles += dx.tail<kAngles>();
    update_frames();
}

std::vector<double> HandModel::state() const {
    std::vector<double> s(9 + 3 + kAngles);
    for (int i = 0; i < 9; ++i) s[size_t(i)] = pose_.R(i / 3, i % 3);
    for (int i = 0; i < 3; ++i) s[size_t(9 + i)] = pose_.t[i];
    for (int i = 0; i < kAngles; ++i) s[size_t(12 + i)] = pose_.angles[i];
    return s;
}

void HandModel::set_state(const std::vector<double>& s) {
    for (int i = 0; i < 9; ++i) pose_.R(i / 3, i % 3) = s[size_t(i)];
    for (int i = 0; i < 3; ++i) pose_.t[i] = s[size_t(9 + i)];
    for (int i = 0; i < kAngles; ++i) pose_.angles[i] = s[size_t(12 + i)];
    update_frames();
}

Eigen::VectorXd HandModel::value() const {
    Eigen::VectorXd v = Eigen::VectorXd::Zero(kPoseDim);
    v.tail<kAngles>() = pose_.angles;
    return v;
}

Eigen::VectorXd HandModel::lower() const {
    Eigen::VectorXd v =
        Eigen::VectorXd::Constant(kPoseDim, -std::numeric_limits<double>::infinity());
    v.tail<kAngles>() = frozen_ ? pose_.angles : geometry_.lower;
    return v;
}

Eigen::VectorXd HandModel::upper() const {
    Eigen::VectorXd v =
        Eigen::VectorXd::Constant(kPoseDim, std::numeric_limits<double>::infinity());
    v.tail<kAngles>() = frozen_ ? pose_.angles : geometry_.upper;
    return v;
}

double HandModel::step_size(const Eigen::VectorXd& dx) const {
    // Rotation and angles in radians; translation against 1 cm.
    return std::max({dx.head<3>().lpNorm<Eigen::Infinity>(),
                     dx.segment<3>(3).lpNorm<Eigen::Infinity>() / 0.01,
                     dx.tail<kAngles>().lpNorm<Eigen::Infinity>()});
}

}  // namespace vscan::hand
