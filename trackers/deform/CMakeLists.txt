file(GLOB VSCAN_DEFORM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_deform ${VSCAN_DEFORM_SOURCES})
target_link_libraries(vscan_deform PUBLIC vscan_icp vscan_raycast vscan_io TBB::tbb)
