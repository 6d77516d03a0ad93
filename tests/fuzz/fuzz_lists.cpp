// libFuzzer target: the TUM list readers (rgb.txt / depth.txt / associations.txt) through the
// TumSequence constructor, which also drops duplicates, reports disorder and associates.
// Input: first byte selects the layout (even: associations.txt; odd: rgb.txt and depth.txt,
// split at the first NUL byte); the rest is the file text.
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "io/sequence.hpp"
#include "tests/fuzz/fuzz_util.hpp"

using namespace vscan;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    if (size == 0) return 0;
    namespace fs = std::filesystem;
    const fs::path dir = fuzz::scratch() / "seq";
    fs::create_directories(dir);
    for (const char* f : {"associations.txt", "rgb.txt", "depth.txt", "groundtruth.txt"})
        fs::remove(dir / f);
    const std::string_view text(reinterpret_cast<const char*>(data) + 1, size - 1);
    if (data[0] % 2 == 0) {
        fuzz::write_file(dir / "associations.txt", text);
    } else {
        const size_t nul = text.find('\0');
        fuzz::write_file(dir / "rgb.txt", text.substr(0, nul));
        fuzz::write_file(dir / "depth.txt",
                         nul == std::string_view::npos ? "" : text.substr(nul + 1));
    }
    SequenceOptions options;
    options.intrinsics = parse_intrinsics("50,50,19.5,14.5", 40, 30);
    try {
        const TumSequence seq(dir.string(), options);
        if (seq.size() == 0) fuzz::fail("a sequence without frames was accepted");
        double previous = -INFINITY;
        for (const FrameEntry& e : seq.entries()) {
            if (!std::isfinite(e.depth_timestamp) || !std::isfinite(e.rgb_timestamp))
                fuzz::fail("non-finite timestamp accepted");
            if (data[0] % 2 == 1) {
                // Associated lists come out in time order, each pair within the window.
                if (!e.rgb_path.empty() &&
                    !(std::abs(e.rgb_timestamp - e.depth_timestamp) < options.max_time_difference))
                    fuzz::fail("pair outside the association window");
                if (e.rgb_timestamp < previous) fuzz::fail("associated frames out of order");
                previous = e.rgb_timestamp;
            }
        }
        for (const std::string& w : seq.warnings())
            if (w.find(dir.string()) == std::string::npos) fuzz::fail("warning names no file");
    } catch (const std::runtime_error& e) {
        fuzz::require_named(e.what(), dir.string());
    }
    return 0;
}
