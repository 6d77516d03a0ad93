// libFuzzer target: read_mesh (OpenMesh readers behind vscan's header checks) for one format,
// chosen at compile time (VSCAN_FUZZ_EXT: ".ply", ".obj" or ".off"). read_mesh takes a path, so
// every input is written to a scratch file first: this is the code path the CLI runs.
#include <cmath>
#include <stdexcept>

#include "io/mesh_io.hpp"
#include "tests/fuzz/fuzz_util.hpp"

using namespace vscan;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string path = (fuzz::scratch() / ("mesh" VSCAN_FUZZ_EXT)).string();
    fuzz::write_file(path, std::string_view(reinterpret_cast<const char*>(data), size));
    try {
        const TriMesh mesh = read_mesh(path);
        for (const auto fh : mesh.faces())
            for (const auto vh : mesh.fv_range(fh))
                if (vh.idx() < 0 || size_t(vh.idx()) >= mesh.n_vertices())
                    fuzz::fail("face refers to a vertex that does not exist");
        // A mesh that was read must also be writable (non-finite points are refused by name).
        try {
            write_ply((fuzz::scratch() / "out.ply").string(), mesh);
        } catch (const std::runtime_error& e) {
            fuzz::require_named(e.what(), "out.ply");
        }
    } catch (const std::runtime_error& e) {
        fuzz::require_named(e.what(), path);
    }
    return 0;
}
