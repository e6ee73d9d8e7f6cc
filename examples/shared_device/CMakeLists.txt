cmake_minimum_required(VERSION 3.25)
project(vkflow_shared_device LANGUAGES CXX)
find_package(vkflow REQUIRED)
add_executable(shared_device main.cpp)
target_compile_features(shared_device PRIVATE cxx_std_20)
target_link_libraries(shared_device PRIVATE vkflow::vkflow)  # brings Vulkan::Vulkan
