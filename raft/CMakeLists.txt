file(GLOB raft_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vkflow_raft STATIC ${raft_sources})
target_link_libraries(vkflow_raft PUBLIC vkflow_runtime vkflow_shaders nlohmann_json::nlohmann_json
                      PRIVATE vkflow_warnings)

# The scalar reference: plain loops, used only by tests and benchmarks as the oracle.
file(GLOB reference_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/reference/*.cpp)
add_library(vkflow_reference STATIC ${reference_sources})
target_include_directories(vkflow_reference PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/include)
target_link_libraries(vkflow_reference PRIVATE vkflow_warnings)
