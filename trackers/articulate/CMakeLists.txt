file(GLOB VSCAN_ARTICULATE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_articulate ${VSCAN_ARTICULATE_SOURCES})
find_package(PkgConfig REQUIRED)
pkg_check_modules(MAXFLOW REQUIRED IMPORTED_TARGET maxflow)
target_link_libraries(vscan_articulate PUBLIC vscan_deform vscan_icp vscan_raycast vscan_io TBB::tbb
                      PRIVATE PkgConfig::MAXFLOW)
