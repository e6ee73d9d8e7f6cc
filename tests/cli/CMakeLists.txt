# Tests of the `vkflow` tool: they run the built binary and check exit statuses, messages and
# the files it writes.
if(TARGET vkflow_cli)
  file(GLOB cli_test_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
  add_executable(vkflow_cli_tests ${cli_test_sources})
  target_link_libraries(vkflow_cli_tests PRIVATE vkflow_test_support vkflow_raft vkflow_test_io
                        vkflow_runtime GTest::gtest_main vkflow_warnings)
  target_compile_definitions(vkflow_cli_tests PRIVATE VKFLOW_CLI="$<TARGET_FILE:vkflow_cli>")
  add_dependencies(vkflow_cli_tests vkflow_cli)
  # One value per property: gtest_discover_tests splits "a;b" values into separate arguments.
  gtest_discover_tests(vkflow_cli_tests DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT VKFLOW_VALIDATION=1 FIXTURES_REQUIRED vkflow_data)
endif()
