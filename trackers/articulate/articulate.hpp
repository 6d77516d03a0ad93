#pragma once
/// @brief Automatic articulated registration of two shapes (Chang & Zwicker, "Automatic
/// Registration for Articulated Shapes", SGP 2008): no template, markers or segmentation.
///
///  1. features     spin images on ~1500 evenly spread samples of each shape (features.hpp)
///  2. motions      a rigid motion per spin-image match, from the samples' frames, both ways
///                  (source -> target and the inverse of target -> source; motions.hpp)
///  3. clustering   mean-shift in the 6D motion space; the strongest modes are the labels
///  4. labelling    every sample of both shapes gets a motion by alpha-expansion (labelling.hpp):
///                  data   D_i(l) = min(1, d^2 / tau^2 + C (1 - cos theta) / (1 - cos 60)),
///                         d the distance from the moved sample to the other shape and theta
///                         the angle of their normals (1 beyond tau or 60 degrees), so that
///                         missing data costs a bounded amount;
///                  smooth V_ij(a, b) = w_s min(1, potts + | |T_a p_i - T_b p_j| - |p_i - p_j| |
///                         / s) on neighbouring samples (s the sample spacing): a cut where two
///                         motions keep the edge's length (a joint) is cheap;
///                  consistency w_c when sample i's motion moves it next to a sample of the
///                         other shape that carries another motion (target samples use the
///                         inverse motions);
///                  patch proposals (ICP of sample patches) add labels before and after
///                  a first labelling, each used label's motion is re-estimated from its
///                  samples, and labels covering too few samples are dropped;
///  5. refinement   per-part ICP on the core (PiecewiseRigidModel, point-to-plane both ways,
///                  JointTerm at the samples where two parts meet).
/// Every point of the source then moves with the part of its nearest sample.
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "icp/point_cloud.hpp"
#include "icp/solver.hpp"
#include "trackers/articulate/features.hpp"
#include "trackers/articulate/labelling.hpp"
#include "trackers/articulate/motions.hpp"
#include "trackers/articulate/piecewise_rigid.hpp"
#include "trackers/deform/nonrigid.hpp"

namespace vscan::articulate {

struct ArticulateConfig {
    FeatureConfig features;
    MotionSamplingConfig sampling;
    double bandwidth = 0.02;      ///< mean-shift bandwidth h, fraction of the source's diagonal
    double lever = 0.25;          ///< rho, fraction of the diagonal
    int max_labels = 40;          ///< strongest modes kept as labels
    int patches = 150;            ///< patch proposals: seeds (0: none)
    double patch_radius = 0.06;   ///< their radius, fraction of the diagonal
    int patch_starts = 4;         ///< ICP runs per patch, from the labels that fit it best
    double patch_max_cost = 0.3;  ///< a fitted patch's mean data cost must be below this
    int proposal_rounds = 2;      ///< before the labelling, and again after it
    double truncation = 0.04;     ///< tau, fraction of the diagonal
    double max_normal_angle_deg = 60;  ///< a moved sample whose normal differs more is a miss
    /// Part of the data cost from the normals' disagreement: + normal_cost (1 - cos theta) /
    /// (1 - cos theta_max), so that a motion that lays a surface on the other shape at the
    /// wrong angle (a thigh moved by the body's motion) is told from the right one.
    double normal_cost = 1.0;
    double smoothness = 0.5;  ///< w_s
    double potts = 0.2;       ///< the part of V that any label change costs
    /// V's truncation (in units of w_s): a seam that tears the surface apart costs this much
    /// per edge, so a limb laid on its symmetric twin (torn off at its joint) is expensive.
    double smoothness_cap = 1.0;
    int neighbours = 6;        ///< k of the samples' k-nearest-neighbour graph
    double consistency = 0.5;  ///< w_c
    double min_part = 0.01;    ///< labels on fewer source samples (share) are dropped
    int max_cycles = 6;        ///< alpha-expansion cycles
    int refits = 2;            ///< rounds of re-estimating the labels' motions and re-expanding
    /// Limb moves after the labelling: a seam whose edges stretch by more than this many sample
    /// spacings on average is torn, and the parts beyond it are tried moved together.
    double tear_spacings = 2.0;
    int limb_rounds = 8;     ///< rounds of limb moves (each keeps at most one)
    int limb_tries = 12;     ///< limb moves tried at most (each an expansion)
    bool limb_refit = true;  ///< refit a limb's chosen motions and choose again
    /// Hinge candidates per limb move: the limb's root part rotated about its seam with the
    /// anchor, the best this many fitted by ICP (0: none).
    int hinge_starts = 4;
    double limb_gain = 0.0;    ///< a move is tried when it lowers the limb's cost by more
    bool refine = true;        ///< per-part ICP after the labelling
    int refine_points = 4000;  ///< source points in the refinement (farthest-point sampled)
    double joint_weight = 1.0;
    int refine_iterations = 30;
    MeanShiftConfig mean_shift;
};

struct ArticulateTimings {
    double features = 0, motions = 0, clustering = 0, labelling = 0, refinement = 0, total = 0;
};

struct ArticulateResult {
    std::vector<Eigen::Isometry3d> transforms;     ///< per part, source -> target
    std::vector<int> part_size;                    ///< source points per part
    std::vector<int> labels;                       ///< per source point: its part
    std::vector<int> target_labels;                ///< per target point: its part (-1: none)
    std::vector<Eigen::Vector3d> points, normals;  ///< the source moved, in its order
    size_t source_samples = 0, target_samples = 0;
    size_t motions = 0, modes = 0, labels_used = 0;  ///< sampled, found, kept by the labelling
    size_t proposals = 0;                            ///< labels added by patch proposals
    size_t limb_moves = 0;                           ///< limb moves up to the best labelling
    EnergyTerms initial_energy, final_energy;        ///< of the labelling
    ExpansionReport expansion;
    icp::SolverReport refinement;  ///< empty when not refined
    std::vector<Joint> joints;     ///< per pair of parts: mean hinge point, weight = its edges
    std::vector<Eigen::Isometry3d> candidates;  ///< the labels: mode motions, strongest first
    ArticulateTimings seconds;
};

/// Progress: (stage name, stage index from 1, stage count).
using Progress = std::function<void(const std::string&, int, int)>;

/// @brief Registers `source` onto `target` (points with unit normals; see shape_points).
/// Throws std::runtime_error when no motion can be sampled (no distinct features) or none
/// explains any sample.
[[nodiscard]] ArticulateResult register_articulated(const icp::PointCloud& source,
                                                    const icp::PointCloud& target,
                                                    const ArticulateConfig& config = {},
                                                    const Progress& progress = {});

/// @brief The non-rigid refinement from the parts (`--refine nonrigid`): the deformation graph of
/// `vscan deform` on `source` (its vertices in the order of the registration's source points),
/// every node started at the motion of its vertex's part, registered to `target`. Throws as
/// NonRigidRegistration does, and std::invalid_argument when the vertex count differs.
[[nodiscard]] deform::NonRigidResult refine_nonrigid(const TriMesh& source,
                                                     const ArticulateResult& result,
                                                     const deform::Target& target,
                                                     const deform::NonRigidConfig& config);

}  // namespace vscan::articulate
