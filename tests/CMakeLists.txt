find_package(GTest REQUIRED)
include(GoogleTest)
# One GoogleTest file per unit: tests/test_<module>_<unit>.cpp, each its own executable, linked
# against its module (and what that module depends on) only.
file(GLOB VSCAN_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
foreach(src ${VSCAN_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  if(name MATCHES "^test_io_")
    set(libs vscan_io)
  elseif(name MATCHES "^test_icp_")
    set(libs vscan_icp)
  elseif(name MATCHES "^test_(tsdf|raycast)_")
    set(libs vscan_raycast)
  elseif(name MATCHES "^test_datasets_")
    set(libs vscan_datasets)
  elseif(name MATCHES "^test_deform_")
    set(libs vscan_deform)
  elseif(name MATCHES "^test_articulate_")
    set(libs vscan_articulate)
  elseif(name MATCHES "^test_hand_")
    set(libs vscan_hand)
  elseif(name MATCHES "^test_face_")
    set(libs vscan_face)
  else()
    set(libs vscan_scanner vscan_datasets)
  endif()
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ${libs} GTest::gtest_main nlohmann_json::nlohmann_json)
  target_compile_definitions(${name} PRIVATE
    VSCAN_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    VSCAN_SHARED_DATA="${CMAKE_SOURCE_DIR}/../shared/data"
    VSCAN_BINARY_DIR="${CMAKE_BINARY_DIR}")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 1200)
endforeach()

# The 2D registration test compares the sparse Lucas-Kanade tracker with OpenCV's
# calcOpticalFlowPyrLK on real frames.
find_package(OpenCV REQUIRED COMPONENTS core video)
target_link_libraries(test_icp_flow PRIVATE ${OpenCV_LIBS})
# These two read their inputs (images, meshes) through io; the core itself links types only.
target_link_libraries(test_icp_flow PRIVATE vscan_io)
target_link_libraries(test_icp_registration PRIVATE vscan_io)

# The skinned and morph-target glTF tests read the writers' output back with tinygltf, which
# vscan_io links privately.
target_link_libraries(test_io_gltf_skin PRIVATE TinyGLTF::TinyGLTF)
target_link_libraries(test_io_gltf_morph PRIVATE TinyGLTF::TinyGLTF)
