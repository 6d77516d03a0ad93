#include "trackers/hand/hand_terms.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <Eigen/Eigenvalues>

namespace vscan::hand {
namespace {

const HandModel& as_hand(const icp::Model& model) {
    const auto* hand = dynamic_cast<const HandModel*>(&model);
    if (!hand) throw std::invalid_argument("collision term: the model is not a hand");
    return *hand;
}

/// Closest points of segments [p1, q1] and [p2, q2]: parameters s, t in [0, 1] (Ericson,
/// Real-Time Collision Detection, 2005, section 5.1.9).
void closest_segments(const Eigen::Vector3d& p1, const Eigen::Vector3d& q1,
                      const Eigen::Vector3d& p2, const Eigen::Vector3d& q2, double& s, double& t) {
    const Eigen::Vector3d d1 = q1 - p1, d2 = q2 - p2, r = p1 - p2;
    const double a = d1.squaredNorm(), e = d2.squaredNorm(), f = d2.dot(r);
    const double c = d1.dot(r), b = d1.dot(d2);
    const double denom = a * e - b * b;
    s = denom > 1e-18 ? std::clamp((b * f - c * e) / denom, 0.0, 1.0) : 0.0;
    t = (b * s + f) / e;
    if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, 0.0, 1.0);
    } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, 0.0, 1.0);
    }
}

/// The blocks of both bones, ascending and unique, and where each bone's columns go.
void merge_blocks(const std::vector<int>& a, const std::vector<int>& b, std::vector<int>& out) {
    out.clear();
    std::set_union(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out));
}

template <class Fn>
void for_each_finger_pair(const HandModel& hand, const Fn& fn) {
    const auto& prims = hand.geometry().primitives;
    for (size_t i = 0; i < prims.size(); ++i)
        for (size_t j = i + 1; j < prims.size(); ++j) {
            const auto& A = prims[i];
            const auto& B = prims[j];
            if (A.plate || B.plate || A.finger < 0 || B.finger < 0 || A.finger == B.finger)
                continue;
            fn(A, B);
        }
}

/// The closest points of two primitives' axes (at parameters s, t along them) and the swept
/// radii there: the pills overlap by ra + rb - |ca - cb|.
struct AxisContact {
    double s = 0, t = 0, ra = 0, rb = 0;
    Eigen::Vector3d ca, cb;
};

AxisContact axis_contact(const HandModel& hand, const Primitive& A, const Primitive& B) {
    const Eigen::Vector3d a0 = hand.world(A.bone, A.a), a1 = hand.world(A.bone, A.b);
    const Eigen::Vector3d b0 = hand.world(B.bone, B.a), b1 = hand.world(B.bone, B.b);
    AxisContact c;
    closest_segments(a0, a1, b0, b1, c.s, c.t);
    c.ra = A.ra + c.s * (A.rb - A.ra);
    c.rb = B.ra + c.t * (B.rb - B.ra);
    c.ca = a0 + c.s * (a1 - a0);
    c.cb = b0 + c.t * (b1 - b0);
    return c;
}

}  // namespace

void CollisionTerm::declare(const icp::Model& model, icp::SparsityPattern& pattern) const {
    const HandModel& hand = as_hand(model);
    std::vector<int> blocks;
    for_each_finger_pair(hand, [&](const Primitive& A, const Primitive& B) {
        merge_blocks(hand.bone_blocks(A.bone), hand.bone_blocks(B.bone), blocks);
        pattern.add(blocks);
    });
}

void CollisionTerm::update(const icp::Model& model) {
    const HandModel& hand = as_hand(model);
    contacts_.clear();
    for_each_finger_pair(hand, [&](const Primitive& A, const Primitive& B) {
        const AxisContact c = axis_contact(hand, A, B);
        if ((c.ca - c.cb).norm() >= c.ra + c.rb + margin_) return;
        contacts_.push_back({A.bone, B.bone, A.a + c.s * (A.b - A.a), B.a + c.t * (B.b - B.a),
                             c.ra + c.rb + margin_});
    });
}

void CollisionTerm::linearise(const icp::Model& model, icp::NormalEquations& equations) const {
    if (weight_ <= 0) return;
    const HandModel& hand = as_hand(model);
    icp::PointJacobian Ja, Jb;
    std::vector<int> blocks;
    Eigen::MatrixXd row;
    for (const Contact& c : contacts_) {
        const Eigen::Vector3d pa = hand.world(c.bone_a, c.local_a),
                              pb = hand.world(c.bone_b, c.local_b);
        const Eigen::Vector3d d = pa - pb;
        const double len = d.norm();
        if (!(len > 1e-9) || !(c.radius_sum - len > 0)) continue;  // separated since update()
        const Eigen::Vector3d n = d / len;
        hand.point_jacobian(c.bone_a, pa, Ja);
        hand.point_jacobian(c.bone_b, pb, Jb);
        merge_blocks(Ja.blocks, Jb.blocks, blocks);
        row.setZero(1, [&] {
            int cols = 0;
            for (int b : blocks) cols += model.layout().size(b);
            return cols;
        }());
        // r = radius_sum - |pa - pb|: dr = -n . (Ja - Jb) dx, each bone's columns placed by block.
        auto place = [&](const icp::PointJacobian& J, double sign) {
            int src = 0;
            for (int b : J.blocks) {
                int dst = 0;
                for (int o : blocks) {
                    if (o == b) break;
                    dst += model.layout().size(o);
                }
                const int w = model.layout().size(b);
                row.block(0, dst, 1, w) += sign * (-n.transpose() * J.J.block(0, src, 3, w));
                src += w;
            }
        };
        place(Ja, 1.0);
        place(Jb, -1.0);
        equations.add(blocks, row, Eigen::Matrix<double, 1, 1>(c.radius_sum - len), weight_);
    }
}

double CollisionTerm::cost(const icp::Model& model, const Eigen::VectorXd&) const {
    const HandModel& hand = as_hand(model);
    double sum = 0;
    for (const Contact& c : contacts_) {
        const double r = c.radius_sum -
                         (hand.world(c.bone_a, c.local_a) - hand.world(c.bone_b, c.local_b)).norm();
        if (r > 0) sum += r * r;
    }
    return weight_ * sum;
}

icp::TermReport CollisionTerm::report(const icp::Model& model) const {
    icp::TermReport r = Term::report(model);
    r.residuals = r.inliers = contacts_.size();
    return r;
}

double CollisionTerm::max_penetration(const HandModel& hand) {
    double worst = -std::numeric_limits<double>::infinity();
    for_each_finger_pair(hand, [&](const Primitive& A, const Primitive& B) {
        const AxisContact c = axis_contact(hand, A, B);
        worst = std::max(worst, c.ra + c.rb - (c.ca - c.cb).norm());
    });
    return worst;
}

// ---------------------------------------------------------------------------------------------
PosePrior default_pose_prior() {
    PosePrior p;
    for (int f = 0; f < kFingers; ++f) {
        p.mean[4 * f] = 0.0;
        for (int k = 1; k < 4; ++k) p.mean[4 * f + k] = f == 0 ? -0.1 : -0.25;
    }
    p.sqrt_information = Eigen::Matrix<double, kAngles, kAngles>::Identity() / 0.6;
    return p;
}

PosePrior learn_pose_prior(const std::vector<Eigen::Matrix<double, kPoseDim, 1>>& postures,
                           double ridge) {
    if (postures.size() < 2) throw std::invalid_argument("pose prior: needs at least two postures");
    PosePrior p;
    p.mean.setZero();
    for (const auto& x : postures) p.mean += x.tail<kAngles>();
    p.mean /= double(postures.size());
    Eigen::Matrix<double, kAngles, kAngles> C = Eigen::Matrix<double, kAngles, kAngles>::Zero();
    for (const auto& x : postures) {
        const Eigen::Matrix<double, kAngles, 1> d = x.tail<kAngles>() - p.mean;
        C += d * d.transpose();
    }
    C /= double(postures.size() - 1);
    C.diagonal().array() += ridge;
    // L = C^-1/2 (symmetric), so |L d|^2 = d^T C^-1 d.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, kAngles, kAngles>> es(C);
    p.sqrt_information = es.eigenvectors() *
                         es.eigenvalues().cwiseMax(1e-12).cwiseInverse().cwiseSqrt().asDiagonal() *
                         es.eigenvectors().transpose();
    p.source = "learnt";
    return p;
}

}  // namespace vscan::hand
