#pragma once
/// @brief The options of articulated registration (articulate::ArticulateConfig), shared by
/// `vscan articulate` and `vscan articulate-bench` so that both read the same names and defaults.
#include <CLI/CLI.hpp>

#include "tools/deform_options.hpp"
#include "trackers/articulate/articulate.hpp"
#include "trackers/articulate/sequence.hpp"

namespace vscan::cli {

inline void add_articulate_options(CLI::App* c, articulate::ArticulateConfig& a) {
    const std::string g = "Articulated registration";
    c->add_option("--samples", a.features.samples, "Samples per shape (farthest-point)")
        ->capture_default_str()
        ->check(CLI::Range(20, 100000))
        ->group(g);
    c->add_option("--spin-radius", a.features.spin_radius,
                  "Spin-image support radius, fraction of SOURCE's bounding-box diagonal")
        ->capture_default_str()
        ->check(CLI::Range(1e-3, 1.0))
        ->group(g);
    c->add_option("--matches", a.sampling.matches_per_point,
                  "Spin-image matches per sample that each give two motions")
        ->capture_default_str()
        ->check(CLI::Range(1, 100))
        ->group(g);
    c->add_option("--bandwidth", a.bandwidth,
                  "Mean-shift bandwidth in the motion space, fraction of the diagonal")
        ->capture_default_str()
        ->check(CLI::Range(1e-4, 1.0))
        ->group(g);
    c->add_option("--modes", a.max_labels, "Strongest motion modes kept as candidate parts")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000))
        ->group(g);
    c->add_option("--truncation", a.truncation,
                  "Data-term truncation tau (missing data), fraction of the diagonal")
        ->capture_default_str()
        ->check(CLI::Range(1e-4, 1.0))
        ->group(g);
    c->add_option("--normal-cost", a.normal_cost,
                  "Data cost of a normal disagreement at the gate's angle (relative to tau's)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber)
        ->group(g);
    c->add_option("--smoothness", a.smoothness, "Weight of the edge-length smoothness term")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber)
        ->group(g);
    c->add_option("--smoothness-cap", a.smoothness_cap,
                  "Truncation of the smoothness cost per edge (units of --smoothness)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber)
        ->group(g);
    c->add_option("--consistency", a.consistency,
                  "Weight of the symmetric consistency term (source and target labels agree)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber)
        ->group(g);
    c->add_option("--min-part", a.min_part, "Smallest part, share of the source's samples")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 0.5))
        ->group(g);
    c->add_option("--limb-moves", a.limb_tries,
                  "Limb moves tried at most after the labelling: the parts beyond a torn seam "
                  "relabelled together (0: none)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber)
        ->group(g);
    c->add_option("--tear", a.tear_spacings,
                  "A seam whose edges stretch by more than this many sample spacings on average "
                  "is torn (limb moves)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber)
        ->group(g);
    c->add_option("--joint-weight", a.joint_weight,
                  "Weight of the joint term in the per-part refinement")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber)
        ->group(g);
}

/// How a sequence tracked frame by frame starts each frame (`vscan deform --sequence`,
/// `vscan deform-bench --sequence`): the command-line form of articulate::SequenceTrackConfig.
struct SequenceStartArgs {
    std::string init = "articulated";
    bool no_guard = false;
    double guard_margin = 0.0;
    /// of --init articulated (no limb moves by default: sequence_articulate_defaults)
    articulate::ArticulateConfig articulate = articulate::sequence_articulate_defaults();

    [[nodiscard]] articulate::SequenceTrackConfig config() const {
        articulate::SequenceTrackConfig track;
        track.init = articulate::parse_sequence_init(init);
        track.guard = !no_guard;
        track.guard_margin = guard_margin;
        track.articulate = articulate;
        return track;
    }
};

/// --init, --no-guard, --guard-margin and the articulated registration's options.
inline void add_sequence_start_options(CLI::App* c, SequenceStartArgs& s) {
    c->add_option("--init", s.init,
                  "--sequence: each frame's start, 'articulated' (the previous result registered "
                  "part by part onto the frame first, guarded by the previous start) or "
                  "'previous'")
        ->capture_default_str()
        ->check(CLI::IsMember({"articulated", "previous"}));
    c->add_flag("--no-guard", s.no_guard,
                "--sequence with --init articulated: keep the articulated start's result "
                "without also registering from the previous result");
    c->add_option("--guard-margin", s.guard_margin,
                  "--sequence with --init articulated: the previous start is kept only when its "
                  "data fit is better by more than this share")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    add_articulate_options(c, s.articulate);
}

/// The deformation graph's options (as in `vscan deform`), for --refine nonrigid, in their own
/// help group.
inline void add_nonrigid_refine_options(CLI::App* c, deform::NonRigidConfig& n) {
    const size_t before = c->get_options().size();
    add_nonrigid_options(c, n);
    const auto options = c->get_options({});
    for (size_t i = before; i < options.size(); ++i)
        options[i]->group("Non-rigid refinement (--refine nonrigid; as in vscan deform)");
}

}  // namespace vscan::cli
