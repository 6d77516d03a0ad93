file(GLOB VSCAN_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/vscan*.cpp)
add_executable(vscan ${VSCAN_CLI_SOURCES})
target_link_libraries(vscan PRIVATE vscan_face vscan_hand vscan_articulate vscan_deform vscan_scanner vscan_datasets vscan_icp vscan_tsdf
                      vscan_raycast vscan_io CLI11::CLI11 nlohmann_json::nlohmann_json)

# Google Benchmark micro-benchmarks of the hot stages (tools/microbench.cpp).
if(VSCAN_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(vscan_microbench microbench.cpp)
  target_link_libraries(vscan_microbench PRIVATE vscan_scanner vscan_datasets vscan_icp
                        vscan_tsdf vscan_raycast vscan_io benchmark::benchmark)
endif()
