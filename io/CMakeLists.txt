# Header-only: the types the core and the TSDF share with io/, so that they depend on types, not
# on readers. vscan_types: Image (io/image.hpp) and the pinhole camera (io/intrinsics.hpp).
add_library(vscan_types INTERFACE)
target_link_libraries(vscan_types INTERFACE Eigen3::Eigen)
# vscan_mesh_type: the triangle mesh (io/mesh.hpp, io/openmesh_warnings.hpp), an OpenMesh type;
# OpenMesh's headers refuse to compile without _USE_MATH_DEFINES.
add_library(vscan_mesh_type INTERFACE)
target_link_libraries(vscan_mesh_type INTERFACE OpenMeshCore)
target_compile_definitions(vscan_mesh_type INTERFACE _USE_MATH_DEFINES)

file(GLOB VSCAN_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_io ${VSCAN_IO_SOURCES})
target_link_libraries(vscan_io PUBLIC vscan_types vscan_mesh_type TBB::tbb Threads::Threads
                      PRIVATE ${OpenCV_LIBS} TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json)
