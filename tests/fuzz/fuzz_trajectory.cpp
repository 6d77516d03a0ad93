// libFuzzer target: the TUM trajectory reader (`timestamp tx ty tz qx qy qz qw` per line).
#include <cmath>
#include <sstream>
#include <stdexcept>

#include "io/trajectory.hpp"
#include "tests/fuzz/fuzz_util.hpp"

using namespace vscan;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
    try {
        const Trajectory t = read_trajectory(in, "fuzz.txt");
        for (size_t i = 0; i < t.size(); ++i) {
            if (!std::isfinite(t[i].timestamp)) fuzz::fail("non-finite timestamp");
            if (i > 0 && t[i].timestamp < t[i - 1].timestamp) fuzz::fail("not sorted");
            const double det = t[i].T_world_camera.linear().determinant();
            if (!(std::abs(det - 1.0) < 1e-6)) fuzz::fail("rotation is not a rotation");
            if (!t[i].T_world_camera.translation().allFinite()) fuzz::fail("non-finite pose");
        }
        // What was read writes back and reads back the same number of poses.
        write_trajectory((fuzz::scratch() / "t.txt").string(), t);
        if (read_trajectory((fuzz::scratch() / "t.txt").string()).size() != t.size())
            fuzz::fail("round trip changed the pose count");
    } catch (const std::runtime_error& e) {
        fuzz::require_named(e.what(), "fuzz.txt");
    }
    return 0;
}
