# vkflow's examples of the core library, built as an outside project against an installed vkflow:
#   cmake -S examples -B build-examples -DCMAKE_PREFIX_PATH=<vkflow prefix>
# They need Vulkan and nothing else (no OpenCV; the install test checks that). flow_files, which
# uses the io library (find_package(vkflow COMPONENTS io)), is a project of its own.
cmake_minimum_required(VERSION 3.25)
project(vkflow_examples LANGUAGES CXX)
add_subdirectory(flow_pair)
add_subdirectory(shared_device)
