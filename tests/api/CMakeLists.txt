# The library's tests: the C++ API (GoogleTest, against libvkflow.a so the internal oracles
# are at hand), the steady-state check in its own executable, a C program against
# libvkflow.so, and the install test that builds examples/ against the installed package.
file(GLOB api_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(vkflow_api_tests ${api_test_sources})
target_include_directories(vkflow_api_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(vkflow_api_tests PRIVATE vkflow_static vkflow_reference vkflow_test_support
                      GTest::gtest_main vkflow_warnings)
gtest_discover_tests(vkflow_api_tests DISCOVERY_TIMEOUT 60
                     PROPERTIES ENVIRONMENT "VKFLOW_VALIDATION=1;OMP_NUM_THREADS=1"
                                FIXTURES_REQUIRED vkflow_data)

# Replaces operator new to count host allocations; no validation layer (it allocates inside
# vkQueueSubmit, which would be counted against vkflow).
add_executable(vkflow_api_steady_state_tests steady_state.cpp)
target_include_directories(vkflow_api_steady_state_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(vkflow_api_steady_state_tests PRIVATE vkflow_static vkflow_test_support
                      GTest::gtest_main vkflow_warnings)
gtest_discover_tests(vkflow_api_steady_state_tests DISCOVERY_TIMEOUT 60
                     PROPERTIES ENVIRONMENT "VKFLOW_VALIDATION=0;OMP_NUM_THREADS=1"
                                FIXTURES_REQUIRED vkflow_data)

# C, linking the shared library only.
add_executable(vkflow_c_api_test c_api_test.c)
set_target_properties(vkflow_c_api_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_compile_options(vkflow_c_api_test PRIVATE -Wall -Wextra -Wpedantic)
target_link_libraries(vkflow_c_api_test PRIVATE vkflow::vkflow m)
add_test(NAME api_c_test
         COMMAND vkflow_c_api_test ${PROJECT_BINARY_DIR}/golden/raft_small_weights.safetensors
                 ${PROJECT_BINARY_DIR}/golden/raft_small_128x160.safetensors)
set_tests_properties(api_c_test PROPERTIES FIXTURES_REQUIRED vkflow_data SKIP_RETURN_CODE 77
                                           ENVIRONMENT "VKFLOW_VALIDATION=1")

# The rest of the C API's parity with the C++ one (device listing, timings, device-buffer
# output, input formats), also in C against the shared library; it calls Vulkan itself too
# (the loader as the listing's oracle, and buffers on the engine's device).
add_executable(vkflow_c_api_parity_test c_api_parity_test.c)
set_target_properties(vkflow_c_api_parity_test PROPERTIES C_STANDARD 99 C_STANDARD_REQUIRED ON)
target_compile_options(vkflow_c_api_parity_test PRIVATE -Wall -Wextra -Wpedantic)
target_link_libraries(vkflow_c_api_parity_test PRIVATE vkflow::vkflow Vulkan::Vulkan m)
add_test(NAME api_c_parity_test
         COMMAND vkflow_c_api_parity_test ${PROJECT_BINARY_DIR}/golden/raft_small_weights.safetensors
                 ${PROJECT_BINARY_DIR}/golden/raft_small_128x160.safetensors)
set_tests_properties(api_c_parity_test PROPERTIES FIXTURES_REQUIRED vkflow_data SKIP_RETURN_CODE 77
                                                  ENVIRONMENT "VKFLOW_VALIDATION=1")

# cmake --install into a scratch prefix, then examples/ as an outside project against it, built
# with this build's compiler and linker flags (so under scripts/sanitize.sh they are sanitized).
add_test(NAME api_install_test
         COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR}
                 -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_test
                 -DPYTHON=${VKFLOW_PYTHON}
                 -DWEIGHTS=${PROJECT_BINARY_DIR}/golden/raft_small_weights.safetensors
                 "-DC_FLAGS=${CMAKE_C_FLAGS}" "-DCXX_FLAGS=${CMAKE_CXX_FLAGS}"
                 "-DLINKER_FLAGS=${CMAKE_EXE_LINKER_FLAGS}"
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/install_test.cmake)
set_tests_properties(api_install_test PROPERTIES FIXTURES_REQUIRED vkflow_data TIMEOUT 600
                                                 ENVIRONMENT "OMP_NUM_THREADS=1")
