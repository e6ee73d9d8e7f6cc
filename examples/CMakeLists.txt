# vkflow's examples, built as an outside project against an installed vkflow:
#   cmake -S examples -B build-examples -DCMAKE_PREFIX_PATH=<vkflow prefix>
cmake_minimum_required(VERSION 3.25)
project(vkflow_examples LANGUAGES CXX)
add_subdirectory(flow_pair)
add_subdirectory(shared_device)
