// vscan flow: dense optical flow between two images (Lucas–Kanade or Horn–Schunck).
#include <chrono>
#include <cstdio>

#include "datasets/plots.hpp"
#include "icp/horn_schunck.hpp"
#include "icp/lucas_kanade.hpp"
#include "io/flow_io.hpp"
#include "io/image_io.hpp"
#include "tools/commands.hpp"

namespace vscan::cli {

Command add_flow_command(CLI::App& app) {
    struct Args {
        std::string first, second, output = "flow.png", flo, method = "lk";
        int levels = 0, window = icp::LucasKanadeConfig{}.window, iterations = 0;
        float alpha = icp::HornSchunckConfig{}.alpha;
        float min_eigenvalue = icp::LucasKanadeConfig{}.min_eigenvalue;
        float max_flow = 0.0f;
    };
    auto a = std::make_shared<Args>();
    auto* c = app.add_subcommand("flow", "Dense optical flow from image I to image J");
    c->footer(
        "Writes the Middlebury colour-coded flow (white = still, hue = direction) and optionally "
        "the .flo file.\nExample:\n  vscan flow frame0.png frame1.png -o flow.png --flo flow.flo "
        "--method hs");
    c->add_option("I", a->first, "First image (PNG, JPEG, ...)")
        ->required()
        ->check(CLI::ExistingFile);
    c->add_option("J", a->second, "Second image, same size")->required()->check(CLI::ExistingFile);
    c->add_option("-o,--output", a->output, "Colour-coded flow PNG")->capture_default_str();
    c->add_option("--flo", a->flo, "Also write the flow as a Middlebury .flo file");
    c->add_option("--method", a->method, "lk: pyramidal Lucas-Kanade, hs: Horn-Schunck")
        ->check(CLI::IsMember({"lk", "hs"}))
        ->capture_default_str();
    c->add_option("--levels", a->levels, "Pyramid levels (0: the method's default, lk 4, hs 5)");
    c->add_option("--window", a->window, "lk: window side in pixels (odd)")->capture_default_str();
    c->add_option("--alpha", a->alpha, "hs: smoothness weight, intensities in [0, 1]")
        ->capture_default_str();
    c->add_option("--iterations", a->iterations,
                  "lk: Gauss-Newton steps per level; hs: SOR sweeps per warp (0: default)");
    c->add_option("--min-eigen", a->min_eigenvalue,
                  "lk: structure-tensor eigenvalue per window pixel below which a pixel is "
                  "invalid (black)")
        ->capture_default_str();
    c->add_option("--max-flow", a->max_flow, "Flow (px) at the rim of the colour wheel (0: max)");
    return {c, [a] {
                const icp::GrayImage I = icp::to_gray(read_rgb(a->first));
                const icp::GrayImage J = icp::to_gray(read_rgb(a->second));
                const auto t0 = std::chrono::steady_clock::now();
                icp::FlowField flow;
                if (a->method == "lk") {
                    icp::LucasKanadeConfig config;
                    if (a->levels > 0) config.levels = a->levels;
                    if (a->iterations > 0) config.iterations = a->iterations;
                    config.window = a->window;
                    config.min_eigenvalue = a->min_eigenvalue;
                    flow = icp::lucas_kanade_dense(I, J, config);
                } else {
                    icp::HornSchunckConfig config;
                    if (a->levels > 0) config.levels = a->levels;
                    if (a->iterations > 0) config.iterations = a->iterations;
                    config.alpha = a->alpha;
                    flow = icp::horn_schunck(I, J, config);
                }
                const double ms =
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0)
                        .count();
                write_rgb_png(a->output, eval::flow_to_color(flow, a->max_flow));
                if (!a->flo.empty()) write_flo(a->flo, flow);
                const icp::FlowStats s = icp::flow_stats(flow);
                std::printf(
                    "%s: %dx%d, %s, mean |flow| %.3f px, max %.3f px, valid %.1f%%, %.1f ms\n",
                    a->output.c_str(), flow.width, flow.height, a->method.c_str(), s.mean_magnitude,
                    s.max_magnitude,
                    flow.empty() ? 0.0 : 100.0 * double(s.valid) / double(flow.size()), ms);
                return 0;
            }};
}

}  // namespace vscan::cli
