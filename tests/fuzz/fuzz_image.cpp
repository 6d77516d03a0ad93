// libFuzzer target: the image readers (PNG header check, then OpenCV decode) on a scratch file.
// OpenCV itself is not instrumented; what this guards is vscan's size checks and error paths
// and, through ASan's allocator, any allocation a lying header would cause.
#include <stdexcept>

#include "io/image_io.hpp"
#include "tests/fuzz/fuzz_util.hpp"

using namespace vscan;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = (fuzz::scratch() / "image.png").string();
    fuzz::write_file(path, std::string_view(reinterpret_cast<const char*>(data), size));
    try {
        const DepthImage depth = read_depth(path, 5000.0);
        if (size_t(depth.width) * size_t(depth.height) != depth.size()) fuzz::fail("bad size");
    } catch (const std::runtime_error& e) {
        fuzz::require_named(e.what(), path);
    }
    try {
        const ColorImage color = read_rgb(path);
        if (size_t(color.width) * size_t(color.height) != color.size()) fuzz::fail("bad size");
    } catch (const std::runtime_error& e) {
        fuzz::require_named(e.what(), path);
    }
    return 0;
}
