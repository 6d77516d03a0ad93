file(GLOB VSCAN_ICP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_icp ${VSCAN_ICP_SOURCES})
# The core needs io's types only, not its readers.
target_link_libraries(vscan_icp PUBLIC vscan_types Eigen3::Eigen TBB::tbb nanoflann::nanoflann)
# The per-point loops of the residual kernels vectorise (SSE2 baseline) only when sqrt need not
# set errno and selects may evaluate both sides; neither changes results (no -ffast-math).
target_compile_options(vscan_icp PRIVATE -fno-math-errno -fno-trapping-math)
