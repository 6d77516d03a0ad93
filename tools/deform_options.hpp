#pragma once
/// @brief The options of the non-rigid registration (deform::NonRigidConfig), shared by
/// `vscan deform` and `vscan deform-bench` so that both read the same names and defaults.
#include <CLI/CLI.hpp>

#include "trackers/deform/nonrigid.hpp"

namespace vscan::cli {

inline void add_nonrigid_options(CLI::App* c, deform::NonRigidConfig& n) {
    c->add_option("--node-spacing", n.graph.node_spacing,
                  "Deformation-graph node spacing, fraction of SOURCE's bounding-box diagonal")
        ->capture_default_str()
        ->check(CLI::Range(1e-4, 1.0));
    c->add_option("--node-neighbours", n.graph.neighbours, "Nodes per vertex (k)")
        ->capture_default_str()
        ->check(CLI::Range(1, 16));
    c->add_flag("!--euclidean", n.graph.geodesic,
                "Euclidean vertex-node distances instead of geodesic ones along the mesh");
    c->add_option("--stiffness", n.stiffness_start,
                  "Smoothness weight of the first stage (relative to the data term)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--stiffness-end", n.stiffness_end, "Smoothness weight of the last stage")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--stages", n.stages, "Stiffness stages (relaxed geometrically)")
        ->capture_default_str()
        ->check(CLI::Range(1, 100));
    c->add_option("--iterations", n.iterations, "Levenberg-Marquardt iterations per stage at most")
        ->capture_default_str()
        ->check(CLI::Range(1, 1000));
    c->add_option("--point-weight", n.point_weight,
                  "Weight of point-to-point against point-to-plane")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--landmark-weight", n.landmark_weight, "Weight of the landmarks term")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--symmetric", n.symmetric_weight,
                  "Weight of the target-to-model data term (0: source-to-target only)")
        ->capture_default_str()
        ->check(CLI::NonNegativeNumber);
    c->add_option("--max-distance", n.max_distance_start,
                  "Correspondence gate of the first stage, fraction of the diagonal")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--max-distance-end", n.max_distance_end, "Gate of the last stage")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--kernel-scale", n.kernel_scale_start,
                  "Welsch kernel scale of the first stage, fraction of the diagonal")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--kernel-scale-end", n.kernel_scale_end, "Kernel scale of the last stage")
        ->capture_default_str()
        ->check(CLI::PositiveNumber);
    c->add_option("--max-normal-angle", n.max_normal_angle_deg,
                  "Matches whose normals differ by more (degrees) are dropped")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 180.0));
    c->add_option("--max-normal-angle-reverse", n.max_normal_angle_reverse_deg,
                  "Target-to-model matches whose normals differ by more (degrees) are dropped")
        ->capture_default_str()
        ->check(CLI::Range(0.0, 180.0));
    c->add_option("--normal-rings", n.normal_rings,
                  "Rings over which a mesh target's unit face normals are summed (0: its vertex "
                  "and face normals)")
        ->capture_default_str()
        ->check(CLI::Range(0, 100));
    c->add_option("--search-vertices", n.search_vertices,
                  "On a mesh target: closest points on the triangles around this many nearest "
                  "vertices (0: on all triangles, exact)")
        ->capture_default_str()
        ->check(CLI::Range(0, 16));
    c->add_flag("--drop-border", n.drop_border,
                "On a point-cloud target: drop matches on its border points (a depth view's "
                "silhouette)");
    c->add_flag("!--closest-vertex", n.closest_on_faces,
                "Match to the target's closest vertex instead of the closest point on its faces");
}

}  // namespace vscan::cli
