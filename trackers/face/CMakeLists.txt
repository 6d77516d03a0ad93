file(GLOB VSCAN_FACE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_face ${VSCAN_FACE_SOURCES})
target_link_libraries(vscan_face PUBLIC vscan_trackers_common vscan_datasets vscan_icp vscan_raycast vscan_io
                      TBB::tbb PRIVATE nlohmann_json::nlohmann_json)
