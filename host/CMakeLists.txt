file(GLOB host_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
# The command-line tool's sources (main.cpp, cli_*.cpp) build the executable, not the library.
list(FILTER host_sources EXCLUDE REGEX ".*/(main|cli_[^/]*)\\.cpp$")
add_library(vkflow_host STATIC ${host_sources})
target_link_libraries(vkflow_host PUBLIC vkflow_runtime ${OpenCV_LIBS} Eigen3::Eigen
                      nlohmann_json::nlohmann_json PRIVATE vkflow_warnings)
target_include_directories(vkflow_host PUBLIC ${OpenCV_INCLUDE_DIRS})

# The `vkflow` tool (build/host/vkflow): a client of the public API (include/vkflow: the engine
# and the host-side I/O of vkflow/io.hpp) like any other, linked against the static library.
if(EXISTS ${PROJECT_SOURCE_DIR}/api/CMakeLists.txt)
  file(GLOB cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp
       ${CMAKE_CURRENT_SOURCE_DIR}/cli_*.cpp)
  add_executable(vkflow_cli ${cli_sources})
  set_target_properties(vkflow_cli PROPERTIES OUTPUT_NAME vkflow)
  # Resolved at generate time, so the order of add_subdirectory() calls does not matter.
  target_link_libraries(vkflow_cli PRIVATE
                        $<IF:$<TARGET_EXISTS:vkflow_static>,vkflow_static,vkflow_shared>
                        ${OpenCV_LIBS} vkflow_warnings)  # OpenCV: video files in `vkflow video`
  # The tool's own headers (host/cli_*.hpp); everything else comes from include/vkflow.
  target_include_directories(vkflow_cli PRIVATE ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
  # Last fallback for the default weights: the source tree's weights/default.safetensors.
  target_compile_definitions(vkflow_cli PRIVATE VKFLOW_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  install(TARGETS vkflow_cli RUNTIME DESTINATION bin)
endif()
