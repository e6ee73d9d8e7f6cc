cmake_minimum_required(VERSION 3.25)
project(vkflow VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(VKFLOW_BUILD_TESTS "Build the test suite" ON)
option(VKFLOW_BUILD_BENCHMARKS "Build the benchmarks" ON)
# The Python package (python/): on when Debian's pybind11 (python3-pybind11) is installed.
# Built for Debian's Python, the one the tests run (override with -DPython_EXECUTABLE=...).
if(NOT DEFINED Python_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python_EXECUTABLE /usr/bin/python3)
endif()
set(PYBIND11_FINDPYTHON ON)
find_package(pybind11 CONFIG QUIET)
option(VKFLOW_BUILD_PYTHON "Build the Python package vkflow (pybind11)" ${pybind11_FOUND})

find_package(Vulkan REQUIRED COMPONENTS glslc)
find_package(nlohmann_json REQUIRED)
find_package(Threads REQUIRED)
# Only the io library (core, imgproc, imgcodecs; Eigen for the camera models) and the tool
# (videoio) use these; the core library does not.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
find_package(Eigen3 REQUIRED NO_MODULE)

# Warnings for project code only (not for generated SPIR-V arrays).
add_library(vkflow_warnings INTERFACE)
target_compile_options(vkflow_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow -Wconversion
                                                 -Wno-sign-conversion
                                                 -Wno-missing-field-initializers)

option(VKFLOW_WERROR "Treat compiler warnings as errors (CI builds)" OFF)
if(VKFLOW_WERROR)
  target_compile_options(vkflow_warnings INTERFACE -Werror)
endif()

include(cmake/shaders.cmake)
add_subdirectory(shaders)
add_subdirectory(runtime)
add_subdirectory(raft)
include(GNUInstallDirs)
add_subdirectory(api)  # the core library libvkflow (C++ and C API), its install rules, the package
add_subdirectory(io)   # libvkflow_io: images, flow files, data sets, cameras (OpenCV)
add_subdirectory(cli)  # the `vkflow` tool
include(examples/opencv_flow.cmake)  # an OpenCV program switching from DIS to vkflow
if(VKFLOW_BUILD_PYTHON)
  find_package(pybind11 CONFIG REQUIRED)
  add_subdirectory(python)  # the Python package vkflow (pybind11 over the public API)
endif()

if(VKFLOW_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(VKFLOW_BUILD_BENCHMARKS)
  add_subdirectory(benchmarks)
endif()
