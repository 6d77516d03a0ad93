file(GLOB VSCAN_HAND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vscan_hand ${VSCAN_HAND_SOURCES})
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
target_link_libraries(vscan_hand PUBLIC vscan_trackers_common vscan_datasets vscan_icp vscan_raycast vscan_io TBB::tbb
                      PRIVATE opencv_core opencv_imgproc opencv_imgcodecs)
