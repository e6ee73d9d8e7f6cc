find_package(GTest REQUIRED)
include(GoogleTest)

set(VKFLOW_SHARED_DEFAULT "${PROJECT_SOURCE_DIR}/../shared")
set(VKFLOW_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with Debian's torch/torchvision")

add_library(vkflow_test_support INTERFACE)
target_include_directories(vkflow_test_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_definitions(vkflow_test_support INTERFACE
  VKFLOW_SHARED_DEFAULT="${VKFLOW_SHARED_DEFAULT}"
  VKFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  VKFLOW_BINARY_DIR="${PROJECT_BINARY_DIR}"
  VKFLOW_PYTHON="${VKFLOW_PYTHON}")

# Test data made once per build tree; every GoogleTest requires the fixture vkflow_data
# (one name: gtest_discover_tests splits list-valued properties).
# Golden fixtures: torchvision with seeded random weights.
add_test(NAME golden_fixtures
         COMMAND ${VKFLOW_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/golden/make_golden.py
                 ${PROJECT_BINARY_DIR}/golden)
set_tests_properties(golden_fixtures PROPERTIES FIXTURES_SETUP vkflow_data ENVIRONMENT OMP_NUM_THREADS=1)

# The official RAFT-small checkpoint from ../shared, converted, and torchvision's flow with it.
add_test(NAME official_weights
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/accuracy/prepare_official.sh ${VKFLOW_PYTHON}
                 ${PROJECT_BINARY_DIR}/official)
set_tests_properties(official_weights PROPERTIES FIXTURES_SETUP vkflow_data)

# The io library as the tests use it: linked statically, with the OpenCV and Eigen the tests
# call themselves to make and check their inputs.
add_library(vkflow_test_io INTERFACE)
# opencv_video: cv::DenseOpticalFlow and DIS, for the OpenCV adapter's test.
target_link_libraries(vkflow_test_io INTERFACE vkflow_io_static ${OpenCV_LIBS} opencv_video Eigen3::Eigen)
target_include_directories(vkflow_test_io INTERFACE ${OpenCV_INCLUDE_DIRS})

# One GoogleTest executable per area: tests/<area>/*_test.cpp.
foreach(area runtime ops raft io)
  file(GLOB area_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*.cpp)
  if(area_sources)
    add_executable(vkflow_${area}_tests ${area_sources})
    target_link_libraries(vkflow_${area}_tests PRIVATE vkflow_test_support vkflow_raft
                          vkflow_reference vkflow_runtime GTest::gtest_main vkflow_warnings)
    if(area STREQUAL "io" OR area STREQUAL "raft")  # raft: the official-weights accuracy test
      target_link_libraries(vkflow_${area}_tests PRIVATE vkflow_test_io)
    endif()
    gtest_discover_tests(vkflow_${area}_tests DISCOVERY_TIMEOUT 60
                         PROPERTIES ENVIRONMENT VKFLOW_VALIDATION=1 FIXTURES_REQUIRED vkflow_data)
  endif()
endforeach()
# The operators again as on a device whose texel buffers hold one value: every kernel's
# storage-buffer variant (the texel ones run above). One variable: the property is split.
gtest_discover_tests(vkflow_ops_tests DISCOVERY_TIMEOUT 60 TEST_PREFIX "storage_buffers/"
                     PROPERTIES ENVIRONMENT VKFLOW_MAX_TEXEL_ELEMENTS=1
                     FIXTURES_REQUIRED vkflow_data)

# Python: the converter, the fixture script and the trainer (pytest; `slow` tests excluded).
add_test(NAME python_tests
         COMMAND ${VKFLOW_PYTHON} -m pytest -q -m "not slow" -p no:cacheprovider
                 tests/python tests/golden training/tests
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
# The package tests (tests/python/test_package.py) import the build tree's vkflow package and
# read the golden and official fixtures (their two 32-iteration Sintel runs, the package's and
# the tool's, take about 200 s on lavapipe: hence the timeout).
set(vkflow_python_tests_env "OMP_NUM_THREADS=1;VKFLOW_BIN=${PROJECT_BINARY_DIR}/cli/vkflow"
    "VKFLOW_GOLDEN=${PROJECT_BINARY_DIR}/golden;VKFLOW_OFFICIAL=${PROJECT_BINARY_DIR}/official")
if(VKFLOW_BUILD_PYTHON)
  list(APPEND vkflow_python_tests_env "PYTHONPATH=${PROJECT_BINARY_DIR}/python")
endif()
set_tests_properties(python_tests PROPERTIES ENVIRONMENT "${vkflow_python_tests_env}"
                     FIXTURES_REQUIRED vkflow_data TIMEOUT 1500)

foreach(area cli api)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/CMakeLists.txt)
    add_subdirectory(${area})
  endif()
endforeach()

# The device check (benchmarks/device/run.sh) in its quick form, so the command prepared for
# real GPUs is known to work: tests, both models, torchvision, one JSON.
add_test(NAME device_check_quick
         COMMAND bash ${PROJECT_SOURCE_DIR}/benchmarks/device/run.sh --build ${PROJECT_BINARY_DIR}
                 --out ${PROJECT_BINARY_DIR}/device_check --quick --budget 600)
set_tests_properties(device_check_quick PROPERTIES FIXTURES_REQUIRED vkflow_data TIMEOUT 700)
