file(GLOB host_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(FILTER host_sources EXCLUDE REGEX ".*/main\\.cpp$")
add_library(vkflow_host STATIC ${host_sources})
target_link_libraries(vkflow_host PUBLIC vkflow_runtime ${OpenCV_LIBS} Eigen3::Eigen
                      nlohmann_json::nlohmann_json PRIVATE vkflow_warnings)
target_include_directories(vkflow_host PUBLIC ${OpenCV_INCLUDE_DIRS})
