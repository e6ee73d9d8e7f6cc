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

# One GoogleTest executable per area: tests/<area>/*_test.cpp.
foreach(area runtime ops raft host)
  file(GLOB area_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${area}/*.cpp)
  if(area_sources)
    add_executable(vkflow_${area}_tests ${area_sources})
    target_link_libraries(vkflow_${area}_tests PRIVATE vkflow_test_support vkflow_raft
                          vkflow_reference vkflow_host vkflow_runtime GTest::gtest_main
                          vkflow_warnings)
    gtest_discover_tests(vkflow_${area}_tests DISCOVERY_TIMEOUT 60
                         PROPERTIES ENVIRONMENT "VKFLOW_VALIDATION=1")
  endif()
endforeach()

if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/CMakeLists.extra.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/CMakeLists.extra.cmake)
endif()
