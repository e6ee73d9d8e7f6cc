# An application that also uses vkflow's io library (image and flow files; it links OpenCV).
# Its own project, not part of examples/CMakeLists.txt, so that the examples there show that
# the core library alone needs no OpenCV:
#   cmake -S examples/flow_files -B build-flow-files -DCMAKE_PREFIX_PATH=<vkflow prefix>
cmake_minimum_required(VERSION 3.25)
project(vkflow_flow_files LANGUAGES CXX)
find_package(vkflow REQUIRED COMPONENTS io)
add_executable(flow_files main.cpp)
target_compile_features(flow_files PRIVATE cxx_std_20)
target_link_libraries(flow_files PRIVATE vkflow::io)  # brings vkflow::vkflow
# The default weights the package installed, for running without a WEIGHTS argument.
target_compile_definitions(flow_files PRIVATE FLOW_FILES_WEIGHTS="${vkflow_DEFAULT_WEIGHTS}")

# The same program against the static libraries (the package then finds OpenCV for the link).
add_executable(flow_files_static main.cpp)
target_compile_features(flow_files_static PRIVATE cxx_std_20)
target_link_libraries(flow_files_static PRIVATE vkflow::io_static)
target_compile_definitions(flow_files_static PRIVATE FLOW_FILES_WEIGHTS="${vkflow_DEFAULT_WEIGHTS}")
