# libFuzzer targets for the io/ readers (clang only). tools/fuzz.sh configures build-fuzz with
# clang, -DVSCAN_FUZZ=ON -DVSCAN_SANITIZE=ON and -fsanitize=fuzzer-no-link for every library,
# builds these and runs each over its seed corpus in corpus/<name>/ for a bounded time.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "VSCAN_FUZZ needs clang (libFuzzer): configure with "
                      "-DCMAKE_CXX_COMPILER=clang++ (see tools/fuzz.sh)")
endif()

set(VSCAN_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer)
set(VSCAN_FUZZ_TARGETS "")
function(vscan_add_fuzzer name source)
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE vscan_io)
  target_compile_options(${name} PRIVATE ${VSCAN_FUZZ_FLAGS})
  target_link_options(${name} PRIVATE ${VSCAN_FUZZ_FLAGS})
  set(VSCAN_FUZZ_TARGETS ${VSCAN_FUZZ_TARGETS} ${name} PARENT_SCOPE)
endfunction()

vscan_add_fuzzer(fuzz_lists fuzz_lists.cpp)
vscan_add_fuzzer(fuzz_trajectory fuzz_trajectory.cpp)
vscan_add_fuzzer(fuzz_intrinsics fuzz_intrinsics.cpp)
vscan_add_fuzzer(fuzz_image fuzz_image.cpp)
foreach(format ply obj off)
  vscan_add_fuzzer(fuzz_mesh_${format} fuzz_mesh.cpp)
  target_compile_definitions(fuzz_mesh_${format} PRIVATE VSCAN_FUZZ_EXT=".${format}")
endforeach()
add_custom_target(fuzzers DEPENDS ${VSCAN_FUZZ_TARGETS})
