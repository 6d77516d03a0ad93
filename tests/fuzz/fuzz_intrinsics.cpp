// libFuzzer target: the --intrinsics parser ("fx,fy,cx,cy" or "fx,fy,cx,cy,width,height").
#include <stdexcept>
#include <string_view>

#include "io/camera.hpp"
#include "tests/fuzz/fuzz_util.hpp"

using namespace vscan;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string_view text(reinterpret_cast<const char*>(data), size);
    try {
        const Intrinsics k = parse_intrinsics(text);
        if (!k.unmirrored().is_valid()) fuzz::fail("accepted intrinsics are not valid");
        if (k.width > kMaxImageSide || k.height > kMaxImageSide) fuzz::fail("size over bound");
        // What level() makes of them stays usable down a 3-level pyramid.
        if (k.unmirrored().level(2).fx <= 0) fuzz::fail("pyramid level lost its focal length");
    } catch (const std::invalid_argument& e) {
        fuzz::require_named(e.what(), "intrinsics");
    }
    return 0;
}
