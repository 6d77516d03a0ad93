#pragma once
/// @brief One frame of non-rigid sequence tracking (`vscan deform --sequence`) started from an
/// articulated registration of the previous result onto the frame's target.
///
/// Closest-point registration started from the previous frame's result pulls a limb onto the
/// data of its neighbour when a limb moves far between frames (docs/DEFORM.md). With the
/// `articulated` start, the previous result (the deformed template, its vertices and normals)
/// is first registered onto the target by register_articulated (parts found by spin-image motion
/// sampling and graph cuts, a missing part costing a bounded amount: a single depth view is
/// fine), every deformation-graph node is moved on by the motion of its vertex's part, and the
/// non-rigid registration runs from there. Guarded: the frame is also registered from the
/// previous result as it stands, and the start whose result fits the target better (data_fit)
/// is kept, so that an articulated registration that went wrong costs time, not accuracy.
#include <limits>
#include <string>
#include <vector>

#include "trackers/articulate/articulate.hpp"
#include "trackers/deform/nonrigid.hpp"

namespace vscan::articulate {

enum class SequenceInit {
    Previous,     ///< each frame from the previous result (the tracker before this)
    Articulated,  ///< articulated registration of the previous result first, guarded
};

/// @brief "previous" or "articulated"; std::invalid_argument naming the value otherwise.
[[nodiscard]] SequenceInit parse_sequence_init(const std::string& name);
[[nodiscard]] const char* to_string(SequenceInit init);

/// The articulated registration of a sequence's starts: the pair defaults without limb moves.
/// Between consecutive frames a limb moves little, and the moves cost the horse gallop's depth
/// views accuracy (deform-bench --sequence horse_gallop, 2026-12-22: worst visible RMSE 8.96 %
/// without, 11.46 % with the pairs' 12).
[[nodiscard]] inline ArticulateConfig sequence_articulate_defaults() {
    ArticulateConfig c;
    c.limb_tries = 0;
    return c;
}

struct SequenceTrackConfig {
    SequenceInit init = SequenceInit::Articulated;
    ArticulateConfig articulate = sequence_articulate_defaults();
    /// Also register from the previous result and keep the better fit (false: the
    /// articulated start's result always, unless articulation fails).
    bool guard = true;
    /// The guard keeps the previous start only when its fit is better by more than this share
    /// of it (0: whichever fits better; a tie goes to the articulated start).
    double guard_margin = 0.0;
    /// data_fit's truncation, fraction of the template's diagonal (the default last gate of
    /// the non-rigid registration).
    double fit_truncation = 0.03;
};

struct SequenceFrame {
    deform::NonRigidResult result;  ///< the result kept
    deform::NonRigidResult other;   ///< the other start's result (guarded; else empty)
    /// The articulated start: the previous result moved part by part (before the non-rigid
    /// registration; empty when not run).
    std::vector<Eigen::Vector3d> articulated_start;
    SequenceInit kept = SequenceInit::Previous;
    /// data_fit of each start's result, fraction of the diagonal (NaN: not run).
    double fit_previous = std::numeric_limits<double>::quiet_NaN();
    double fit_articulated = std::numeric_limits<double>::quiet_NaN();
    size_t parts = 0;               ///< of the articulated registration
    double articulate_seconds = 0;  ///< the articulated registration alone
    double seconds = 0;             ///< the whole frame
    std::string articulate_error;   ///< why the articulated start was not available, if so
};

/// @brief How well deformed `vertices` fit `target`: the mean of (a) each target point's
/// residual to the closest vertex and (b) each vertex's residual to the closest target point,
/// r = sqrt((n . d)^2 + 0.1 |d|^2) (d the offset, n the target's normal: the data term's
/// plane + 0.1 point weighting), each truncated at `truncation` (units), divided by
/// `diagonal`. (a) is what tells a limb laid
/// on its neighbour's data (that limb's own data left unexplained); (b) adds the same bounded
/// amount for vertices without data under either start.
[[nodiscard]] double data_fit(const std::vector<Eigen::Vector3d>& vertices,
                              const deform::Target& target, double truncation, double diagonal);

/// @brief Registers `reg`'s current deformation onto `target` from the start `config.init`
/// chooses, leaving `reg` at the kept result. Throws as NonRigidRegistration::register_to does
/// (from the previous result); a failure of the articulated registration alone is reported in
/// SequenceFrame::articulate_error and the frame tracked from the previous result.
[[nodiscard]] SequenceFrame track_frame(deform::NonRigidRegistration& reg,
                                        const deform::Target& target,
                                        const SequenceTrackConfig& config);

}  // namespace vscan::articulate
