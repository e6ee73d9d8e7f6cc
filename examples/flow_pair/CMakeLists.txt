cmake_minimum_required(VERSION 3.25)
project(vkflow_flow_pair LANGUAGES CXX)
# The core library only: Vulkan comes with it, no OpenCV anywhere.
find_package(vkflow REQUIRED)
add_executable(flow_pair main.cpp)
target_compile_features(flow_pair PRIVATE cxx_std_20)
target_link_libraries(flow_pair PRIVATE vkflow::vkflow)

# The same program against the static library (needs only Vulkan and the threads library).
add_executable(flow_pair_static main.cpp)
target_compile_features(flow_pair_static PRIVATE cxx_std_20)
target_link_libraries(flow_pair_static PRIVATE vkflow::vkflow_static)
