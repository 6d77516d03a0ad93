// Google Benchmark micro-benchmarks of the scanner's hot stages on one fixed synthetic frame:
// preprocessing, one ICP iteration per pyramid level, TSDF integration, raycast (from scratch
// and from the previous prediction), marching cubes. Every figure is per call, on the frame
// and map that `fixture()` builds once (the synthetic default room, seed 1, frame 150 of 300,
// with the 20 frames before it fused). Run: build/tools/vscan_microbench
// (--benchmark_filter=Raycast, --benchmark_repetitions=5, --benchmark_format=json ...).
#include <benchmark/benchmark.h>

#include <cmath>
#include <cstdio>
#include <memory>

#include "datasets/synth.hpp"
#include "icp/projective.hpp"
#include "raycast/tsdf_raycast.hpp"
#include "scanner/preprocess.hpp"
#include "tsdf/volume.hpp"

using namespace vscan;

namespace {

struct Fixture {
    Intrinsics K;
    datasets::SynthFrame frame;      // the benchmarked frame
    Eigen::Isometry3d T_previous;    // pose of the frame before it
    tsdf::Volume volume;             // the map with frames [first, frame) fused
    raycast::Prediction prediction;  // raycast at T_previous: what the frame is tracked against
    scanner::FramePyramid pyramid;   // the frame, preprocessed
};

constexpr int kFrame = 150;
constexpr int kFusedBefore = 20;

const Fixture& fixture() {
    static const std::unique_ptr<Fixture> f = [] {
        std::fprintf(stderr, "microbench: rendering and fusing %d synthetic frames ...\n",
                     kFusedBefore + 1);
        auto out = std::make_unique<Fixture>();
        datasets::SynthConfig config;
        const Trajectory path = datasets::make_trajectory(config);
        const datasets::Renderer renderer(datasets::make_room(config.seed, config.room));
        out->K = config.K;
        for (int k = kFrame - kFusedBefore; k < kFrame; ++k) {
            const auto frame =
                renderer.render(config.K, path[size_t(k)], config.noise, uint64_t(k));
            // Ground-truth poses: the map is what tracking would have built, without its error.
            out->volume.integrate(frame.depth, frame.color, config.K, frame.T_world_camera);
            out->T_previous = frame.T_world_camera;
        }
        out->frame = renderer.render(config.K, path[size_t(kFrame)], config.noise, kFrame);
        out->prediction = raycast::raycast(out->volume, config.K, out->T_previous);
        scanner::preprocess(out->frame.depth, config.K, scanner::PreprocessConfig{}, out->pyramid);
        return out;
    }();
    return *f;
}

/// One 640x480 frame into a kept pyramid (as the frame loop does), bilateral radius = the arg
/// (0: the filter off).
void BM_Preprocess(benchmark::State& state) {
    const Fixture& f = fixture();
    scanner::PreprocessConfig config;
    config.bilateral_radius = int(state.range(0));
    scanner::FramePyramid pyramid;
    for (auto _ : state) {
        scanner::preprocess(f.frame.depth, f.K, config, pyramid);
        benchmark::DoNotOptimize(pyramid.levels.data());
    }
}

/// One Gauss-Newton iteration (association, residuals, reduction, solve) at pyramid level l.
void BM_IcpIteration(benchmark::State& state) {
    const Fixture& f = fixture();
    const int level = int(state.range(0));
    std::vector<icp::SourceLevel> levels;
    for (const auto& l : f.pyramid.levels) levels.push_back({&l.vertices, &l.normals});
    const icp::ProjectiveModel model{&f.prediction.vertices, &f.prediction.normals, f.prediction.K,
                                     f.prediction.T_world_camera};
    icp::ProjectiveIcpConfig config;
    config.iterations.assign(size_t(level + 1), 0);
    config.iterations[size_t(level)] = 1;
    config.tolerance = 0;
    for (auto _ : state) {
        const icp::Result r = icp::align_projective(levels, model, f.T_previous, config);
        benchmark::DoNotOptimize(r.transform);
    }
}

/// Integration of the frame into a copy of the map (the copy is made outside the timing).
void BM_Integrate(benchmark::State& state) {
    const Fixture& f = fixture();
    for (auto _ : state) {
        state.PauseTiming();
        tsdf::Volume volume = f.volume.clone();
        state.ResumeTiming();
        const auto stats =
            volume.integrate(f.frame.depth, f.frame.color, f.K, f.frame.T_world_camera);
        benchmark::DoNotOptimize(stats);
        state.PauseTiming();
        volume = tsdf::Volume(f.volume.config());  // free outside the timing
        state.ResumeTiming();
    }
}

/// Raycast at the frame's pose: range(0) = 1 starts each ray from the prediction at the
/// previous pose (as the scanner does), 0 from the projected leaf bounds; range(1) = level;
/// range(2) = 1 also samples the colour (as the scanner does where the photometric term is on).
void BM_Raycast(benchmark::State& state) {
    const Fixture& f = fixture();
    raycast::RaycastConfig config;
    config.compute_color = state.range(2) != 0;
    config.level = int(state.range(1));
    const bool from_previous = state.range(0) != 0;
    raycast::Prediction previous = raycast::raycast(f.volume, f.K, f.T_previous, config);
    raycast::Prediction out;
    for (auto _ : state) {
        raycast::raycast_into(f.volume, f.K, f.frame.T_world_camera, config,
                              from_previous ? &previous : nullptr, out);
        benchmark::DoNotOptimize(out.depth.data.data());
    }
}

/// Raycast as the scanner does (from the previous prediction, level 1, colour) with range(0)
/// leaves of observed surface added 30 m behind the camera: a map grown far beyond the view.
/// The per-frame cost should follow what is in view, not the map's size.
void BM_RaycastLargeMap(benchmark::State& state) {
    const Fixture& f = fixture();
    tsdf::Volume volume = f.volume.clone();
    const Eigen::Vector3d behind =
        f.frame.T_world_camera * Eigen::Vector3d(0, 0, -30.0);  // metres, out of view
    const openvdb::Coord c0 = openvdb::Coord::round(
        openvdb::Vec3d(behind.x(), behind.y(), behind.z()) / double(volume.config().voxel_size));
    auto acc = volume.tsdf->getAccessor();
    const int n = int(state.range(0)), side = int(std::ceil(std::sqrt(double(n))));
    for (int k = 0; k < n; ++k)  // a wall of leaves, one observed voxel each
        acc.setValueOn(c0.offsetBy(8 * (k % side), 8 * (k / side), 0), 0.01f);
    raycast::RaycastConfig config;
    config.level = 1;
    raycast::Prediction previous = raycast::raycast(volume, f.K, f.T_previous, config);
    raycast::Prediction out;
    for (auto _ : state) {
        raycast::raycast_into(volume, f.K, f.frame.T_world_camera, config, &previous, out);
        benchmark::DoNotOptimize(out.depth.data.data());
    }
    state.counters["leaves"] = double(volume.leaf_count());
}

void BM_MarchingCubes(benchmark::State& state) {
    const Fixture& f = fixture();
    for (auto _ : state) {
        const tsdf::MeshArrays mesh = f.volume.extract_mesh_arrays(1.0f);
        benchmark::DoNotOptimize(mesh.positions.data());
        state.counters["triangles"] = double(mesh.triangles.size());
    }
    state.counters["leaves"] = double(f.volume.leaf_count());
}

}  // namespace

BENCHMARK(BM_Preprocess)->Arg(2)->Arg(0)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_IcpIteration)->Arg(0)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Integrate)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_Raycast)
    ->ArgNames({"from_previous", "level", "color"})
    ->Args({0, 0, 0})
    ->Args({1, 0, 0})
    ->Args({1, 1, 0})
    ->Args({1, 1, 1})
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RaycastLargeMap)->Arg(0)->Arg(200000)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MarchingCubes)->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
