# A project outside dragd3d that uses it the way a library user would: find_package on an installed
# tree, link the imported targets, nothing else (tests/package/consumer_test.sh builds and runs it).
cmake_minimum_required(VERSION 3.22)
project(dragd3d_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(dragd3d CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE dragd3d::deform dragd3d::mesh)
