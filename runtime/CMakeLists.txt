file(GLOB runtime_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vkflow_runtime STATIC ${runtime_sources})
target_include_directories(vkflow_runtime PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(vkflow_runtime PUBLIC Vulkan::Vulkan Threads::Threads PRIVATE vkflow_warnings)
