# A downstream project that uses only semvis::lie and semvis::camera from an installed semvis
# (tests/package/package_test.sh): it must configure without OpenCV, Ceres, CGAL or TIFF.
cmake_minimum_required(VERSION 3.25)
project(semvis_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(semvis CONFIG REQUIRED COMPONENTS lie camera)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE semvis::camera semvis::lie)
