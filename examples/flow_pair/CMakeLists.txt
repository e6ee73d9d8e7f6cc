cmake_minimum_required(VERSION 3.25)
project(vkflow_flow_pair LANGUAGES CXX)
find_package(vkflow REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
add_executable(flow_pair main.cpp)
target_compile_features(flow_pair PRIVATE cxx_std_20)
target_link_libraries(flow_pair PRIVATE vkflow::vkflow ${OpenCV_LIBS})
target_include_directories(flow_pair PRIVATE ${OpenCV_INCLUDE_DIRS})

# The same program against the static library (needs only Vulkan and OpenCV besides).
add_executable(flow_pair_static main.cpp)
target_compile_features(flow_pair_static PRIVATE cxx_std_20)
target_link_libraries(flow_pair_static PRIVATE vkflow::vkflow_static ${OpenCV_LIBS})
target_include_directories(flow_pair_static PRIVATE ${OpenCV_INCLUDE_DIRS})
