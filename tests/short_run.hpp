#pragma once
// The sanitizer run's short form of the long tests.
#include <cstdlib>
#include <string>

namespace vscan::test_util {

/// True when VSCAN_TEST_SHORT is set (tools/sanitize.sh sets it): the long scan and tracking
/// tests then run fewer frames of the same sequences, with the same assertions. The release run
/// (tools/test.sh) runs them in full.
inline bool short_run() {
    const char* env = std::getenv("VSCAN_TEST_SHORT");
    return env != nullptr && *env != '\0' && std::string(env) != "0";
}

}  // namespace vscan::test_util
