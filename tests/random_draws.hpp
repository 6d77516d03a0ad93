#pragma once
// Random vectors drawn in a defined order. The arguments of one call are evaluated in an
// unspecified order (GCC goes right to left, clang left to right), so
// `Vector3f(g(rng), g(rng), g(rng))` gives each compiler different test data. These draw the
// last component first, as GCC did, so the tests' data are what they were tuned on.

namespace vscan::test_util {

template <class V, class Draw>
V draw3(Draw&& draw) {
    const auto z = draw();
    const auto y = draw();
    const auto x = draw();
    return V(x, y, z);
}

template <class V, class Draw>
V draw4(Draw&& draw) {
    const auto d = draw();
    const auto c = draw();
    const auto b = draw();
    const auto a = draw();
    return V(a, b, c, d);
}

}  // namespace vscan::test_util
