add_library(vscan_trackers_common segment.cpp)
find_package(OpenCV REQUIRED COMPONENTS core imgproc)
target_link_libraries(vscan_trackers_common PUBLIC vscan_io PRIVATE opencv_core opencv_imgproc)
