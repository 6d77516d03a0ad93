file(GLOB VSCAN_TSDF_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_tsdf ${VSCAN_TSDF_SOURCES})
target_link_libraries(vscan_tsdf PUBLIC vscan_types vscan_mesh_type OpenVDB::openvdb TBB::tbb)
# The AVX2 voxel update must round exactly as the scalar one (tests compare the grids bit for
# bit): no a * b + c contracted into an FMA in one path and not the other, whatever -std=gnu++,
# -march or compiler default (GCC's ISO mode is off already; clang's default is on).
target_compile_options(vscan_tsdf PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-ffp-contract=off>)
