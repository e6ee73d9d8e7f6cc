# examples/opencv_flow.cpp, built with the project (not by examples/CMakeLists.txt, whose
# examples need Vulkan only): OpenCV code calling vkflow through include/vkflow/io/opencv.hpp.
# OpenCV's package (found by the top-level CMakeLists.txt) defines a target for every module.
add_executable(vkflow_opencv_flow ${CMAKE_CURRENT_LIST_DIR}/opencv_flow.cpp)
target_include_directories(vkflow_opencv_flow PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(vkflow_opencv_flow PRIVATE vkflow::io opencv_core opencv_imgcodecs
                      opencv_video vkflow_warnings)
set_target_properties(vkflow_opencv_flow PROPERTIES OUTPUT_NAME opencv_flow
                                                    RUNTIME_OUTPUT_DIRECTORY
                                                    ${PROJECT_BINARY_DIR}/examples)
