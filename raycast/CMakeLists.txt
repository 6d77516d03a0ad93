file(GLOB VSCAN_RAYCAST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_raycast ${VSCAN_RAYCAST_SOURCES})
target_link_libraries(vscan_raycast PUBLIC vscan_tsdf vscan_types vscan_mesh_type embree TBB::tbb)
# Header-only: mesh_raycast.cpp seeds closest-point queries with a vertex k-d tree.
target_link_libraries(vscan_raycast PRIVATE nanoflann::nanoflann)
