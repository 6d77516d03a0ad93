#!/usr/bin/env bash
# Builds everything with AddressSanitizer + UndefinedBehaviorSanitizer (VSCAN_SANITIZE=ON, clang,
# -O1 -g1) in build-asan and runs the test suite under ctest; any sanitizer report fails
# the test that triggered it (halt_on_error). Prints how long the build and the tests took.
#
#   tools/sanitize.sh                          # everything but the long scans (below)
#   VSCAN_SANITIZE_EXCLUDE= tools/sanitize.sh  # everything
#   tools/sanitize.sh -R Io                    # extra arguments go to ctest
#
# OpenVDB, TBB, Embree and OpenCV are prebuilt without sanitizers: ASan still checks every
# access vscan's code makes (and every malloc/free through its interceptors), not theirs.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${VSCAN_ASAN_BUILD:-$REPO/build-asan}"
JOBS="${JOBS:-2}"
# Excluded by default: the real-data scans (RealSequences) and the two long synthetic accuracy
# scans (SynthScan 120 frames, SurfelScan 60 frames). Under ASan they took about 3 and 2.8 min each
# (clean clone, session 4) and repeat per frame the code that shorter sanitized tests already run:
# the ScannerCheckpoint scans (TSDF tracking, fusion, raycast, meshing, every writer) and the
# SurfelMap tests. Their accuracy bounds are checked in the normal build. Likewise the two
# 20000-point BlobTests that carry Sparse ICP (150-160 s each under ASan, 5 s in the release
# build): SmallBlob.SparseIcpRecoversThirtyDegreesAndResistsOutliers runs the same code on 3000
# points. NonRigid.HorseGallopWithLandmarks (real data, 28 s under ASan) runs the code that the
# bent-tube tests already sanitize. RegisterArticulated.HorseGallopPair (real data, 45 s under
# ASan) and CliArticulate.RegistersHingedBoxesAndWritesEveryOutput (34 s) run the registration
# that RegisterArticulated.HingedBoxesPartByPart sanitizes; the CLI's bad-input test still runs.
# HandTracker.CalibratesScale (125 s under ASan, 3 s in release) repeats the per-frame fit that
# HandTracker.FitsOneFrameFromPerturbedTruth and the short sequence test sanitize; likewise
# HandTracker.RecoversAfterJump (60 s: the re-initialisation search, which the short sequence's
# first frame also runs) and CliHand.TracksASyntheticSequenceAndWritesEveryOutput (40 s: the
# same command as CliHand.RefusesBadInputNamingTheFile, which writes every output too).
# FaceTracker.IctFaceOneFrame (real model data, 20 s under ASan) runs the tracker code that the
# built-in face's tracker tests sanitize.
# ArticulatedSequence.LargeHingeMotionTrackedOnlyWithTheArticulatedStart (179 s under ASan, the
# slowest sanitized test: three two-frame hinge sequences) runs the guarded articulated start
# that ArticulatedSequence.GuardKeepsTheBetterFit sanitizes, on the same shape.
# FaceLandmarks.LandmarksRecoverAnExpressionDepthAloneDoesNot (130 s under ASan: eighteen
# tracked frames, six seeds by three landmark settings, for a statistical bound) runs the
# landmark term that CliFaceLandmarks sanitizes end to end (synth-face's landmarks tracked by
# vscan face). CliDeform.TracksASequenceIntoFramesAnAnimationAndAReport (84 s: two three-frame
# sequence runs) runs the guarded articulated start that ArticulatedSequence.GuardKeepsTheBetterFit
# sanitizes; the CLI's pair, depth-image and bad-input tests still run here.
EXCLUDE="${VSCAN_SANITIZE_EXCLUDE-RealSequences|NonRigid\.HorseGallop|RegisterArticulated\.HorseGallopPair|CliArticulate\.RegistersHingedBoxes|HandTracker\.CalibratesScale|HandTracker\.RecoversAfterJump|CliHand\.TracksASyntheticSequence|FaceTracker\.IctFaceOneFrame|ArticulatedSequence\.LargeHingeMotion|FaceLandmarks\.LandmarksRecoverAnExpression|CliDeform\.TracksASequence|SynthScan\.TracksFuses|SurfelScan\.SyntheticDefault|BlobTest\.PointToPointAndSparseRecoverThirtyDegrees|BlobTest\.RobustKernelsAndSparseBeatL2WithOutliers}"

# The synthetic sequences the scan tests share are read from the release build's cache
# (tests/synth_cache.hpp; tools/test.sh fills it, and it is filled here when empty): generating
# them under ASan took most of this run's time. The generator is still sanitized by the
# datasets tests, which generate their own.
export VSCAN_TEST_DATA="${VSCAN_TEST_DATA:-$REPO/build/test_data}"
# The scan tests that run here in full take minutes under ASan: with VSCAN_TEST_SHORT they scan
# fewer frames of the same sequences (tests/short_run.hpp: the checkpoint tests 16 of 40 frames,
# the recovery test 10 frames before the jump and 5 after, the negative-focal-length scans 8 of
# 15, the hand tracker's sequence 20 of 40), with the same assertions. The release run
# (tools/test.sh) runs them in full.
export VSCAN_TEST_SHORT="${VSCAN_TEST_SHORT-1}"

# detect_leaks=0: see docs/ROBUSTNESS.md ("Sanitizers") for why leaks are not checked here.
# These are exported before the build too: gtest_discover_tests runs each test binary at build
# time, so a sanitizer report there fails the build.
export ASAN_OPTIONS="${ASAN_OPTIONS:-halt_on_error=1:abort_on_error=1:detect_leaks=0:check_initialization_order=1:strict_string_checks=1:detect_stack_use_after_return=1}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-halt_on_error=1:print_stacktrace=1}"

start=$(date +%s)
# clang -O1 -g1: the instrumented build compiles about 3x faster than gcc -O2 (a measured heavy
# file: 205 s vs 694 s, gcc -O1 319 s), and -O1 is ASan's recommended level; -g1 gives the
# stack traces their line numbers. The micro-benchmarks are not tests: not built here.
"$REPO/tools/setup.sh" --clang
CXX_BIN="${CXX_SANITIZE:-$(command -v clang++ || command -v clang++-14)}"
cmake -S "$REPO" -B "$BUILD" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER="$CXX_BIN" \
    -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DVSCAN_SANITIZE=ON \
    -DVSCAN_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$BUILD" -j"$JOBS"
built=$(date +%s)
echo "sanitize: build took $((built - start)) s"

args=(--test-dir "$BUILD" --output-on-failure -j"$JOBS" --timeout 1800)
[ -n "$EXCLUDE" ] && args+=(-E "$EXCLUDE")
status=0
ctest "${args[@]}" "$@" || status=$?
done_at=$(date +%s)
echo "sanitize: tests took $((done_at - built)) s (excluded: ${EXCLUDE:-nothing})"
exit "$status"
