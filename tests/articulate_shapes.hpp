#pragma once
// A two-part articulated shape with a known answer for the articulated-registration tests: two
// boxes of different cross-sections end to end, the second hinged to the first at the top edge
// of their shared end face, as a point cloud (vertices with outward normals, no faces). Every
// call samples the surface afresh from its own seed, so two poses share no point and no order:
// what the registration must cope with between two scans.
#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "io/mesh.hpp"

namespace vscan::test_util {

/// A hinged pair of slanted boxes: the points (vertex normals set, no faces), each point's
/// part (0 the fixed box, 1 the hinged one) and each part's motion from the straight pose
/// (angle 0, placed at the identity) to this one.
struct HingedShape {
    TriMesh mesh;
    std::vector<int> part;
    Eigen::Isometry3d motion[2];
};

/// Box 0 spans x in [-0.4, 0], y in [-0.05, 0.05], z in [-0.04, 0.04]; box 1 x in [0, 0.4],
/// y in [-0.035, 0.035], z in [-0.03, 0.03]. Each box's far end is cut by a plane slanted in y
/// and z, so that no rotation but the identity maps a box onto itself: a plain box has three
/// 180-degree symmetries, each of which fits the data exactly as well as the true motion, so a
/// part's motion would be decided only at the hinge (see test_articulate_register.cpp). Box 1
/// is turned by `angle_deg` about the hinge (the z axis through (0, 0.035, 0), the top edge of
/// its end face at x = 0): its far end swings up (+y) and a wedge-shaped gap opens below the
/// hinge, so that it never enters box 0. Then the whole shape moves by `placement`. `per_box`
/// points per box, uniform over its area, shuffled together.
inline HingedShape hinged_boxes(
    double angle_deg, unsigned seed, int per_box = 3000,
    const Eigen::Isometry3d& placement = Eigen::Isometry3d::Identity()) {
    struct Box {
        double x0, x1, hy, hz;  // hinge end x0, far end x1 (at y = z = 0), half extents
        double sy, sz;          // the far end's slant: x1 + sy y / hy + sz z / hz
    };
    const Box boxes[2] = {{0.0, -0.4, 0.05, 0.04, 0.05, -0.03},
                          {0.0, 0.4, 0.035, 0.03, 0.04, -0.05}};
    const Eigen::Vector3d hinge(0.0, 0.035, 0.0);
    Eigen::Isometry3d turn = Eigen::Isometry3d::Identity();
    turn.linear() = Eigen::AngleAxisd(angle_deg * M_PI / 180.0, Eigen::Vector3d::UnitZ()).matrix();
    turn.translation() = hinge - turn.linear() * hinge;
    HingedShape out;
    out.motion[0] = placement;
    out.motion[1] = placement * turn;
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    struct Sample {
        Eigen::Vector3d p, n;
        int part;
    };
    std::vector<Sample> samples;
    for (int b = 0; b < 2; ++b) {
        const Box& B = boxes[b];
        // Corner (i, j, k): i = 0 the hinge end, 1 the far end; j, k the sign of y, z.
        Eigen::Vector3d c[2][2][2];
        for (int i = 0; i < 2; ++i)
            for (int j = 0; j < 2; ++j)
                for (int k = 0; k < 2; ++k) {
                    const double y = j ? B.hy : -B.hy, z = k ? B.hz : -B.hz;
                    const double x = i ? B.x1 + B.sy * y / B.hy + B.sz * z / B.hz : B.x0;
                    c[i][j][k] = Eigen::Vector3d(x, y, z);
                }
        // The six planar quads, as two triangles each, normals pointing away from the centre.
        std::vector<std::array<Eigen::Vector3d, 3>> tris;
        const auto quad = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b2,
                              const Eigen::Vector3d& c2, const Eigen::Vector3d& d) {
            tris.push_back({a, b2, c2});
            tris.push_back({a, c2, d});
        };
        quad(c[0][0][0], c[0][1][0], c[0][1][1], c[0][0][1]);  // hinge end
        quad(c[1][0][0], c[1][1][0], c[1][1][1], c[1][0][1]);  // far end
        quad(c[0][0][0], c[1][0][0], c[1][0][1], c[0][0][1]);  // -y
        quad(c[0][1][0], c[1][1][0], c[1][1][1], c[0][1][1]);  // +y
        quad(c[0][0][0], c[1][0][0], c[1][1][0], c[0][1][0]);  // -z
        quad(c[0][0][1], c[1][0][1], c[1][1][1], c[0][1][1]);  // +z
        Eigen::Vector3d centre = Eigen::Vector3d::Zero();
        for (const auto& t : tris) centre += (t[0] + t[1] + t[2]) / 3.0;
        centre /= double(tris.size());
        std::vector<double> cumulative;
        double total = 0;
        for (const auto& t : tris)
            cumulative.push_back(total += 0.5 * (t[1] - t[0]).cross(t[2] - t[0]).norm());
        for (int s = 0; s < per_box; ++s) {
            const size_t f =
                size_t(std::lower_bound(cumulative.begin(), cumulative.end(), u(rng) * total) -
                       cumulative.begin());
            const auto& t = tris[std::min(f, tris.size() - 1)];
            double r1 = u(rng), r2 = u(rng);
            if (r1 + r2 > 1) r1 = 1 - r1, r2 = 1 - r2;
            const Eigen::Vector3d p = t[0] + r1 * (t[1] - t[0]) + r2 * (t[2] - t[0]);
            Eigen::Vector3d n = (t[1] - t[0]).cross(t[2] - t[0]).normalized();
            if (n.dot((t[0] + t[1] + t[2]) / 3.0 - centre) < 0) n = -n;
            samples.push_back({out.motion[b] * p, out.motion[b].linear() * n, b});
        }
    }
    std::shuffle(samples.begin(), samples.end(), rng);
    for (const auto& s : samples) {
        const auto v = out.mesh.add_vertex({float(s.p.x()), float(s.p.y()), float(s.p.z())});
        out.mesh.set_normal(v, {float(s.n.x()), float(s.n.y()), float(s.n.z())});
        out.part.push_back(s.part);
    }
    return out;
}

/// The rigid motion the hinged-shape tests move the whole target by.
inline Eigen::Isometry3d hinged_placement() {
    Eigen::Isometry3d G = Eigen::Isometry3d::Identity();
    G.linear() = Eigen::AngleAxisd(0.6, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
    G.translation() = Eigen::Vector3d(0.3, -0.2, 0.15);
    return G;
}

}  // namespace vscan::test_util
