# The `vkflow` tool (build/cli/vkflow, namespace vkflow::cli): a client of the public API like
# any other, linked against the static core and io libraries. Reading videos (`vkflow video`)
# is the tool's own business, so it alone links OpenCV's videoio.
file(GLOB cli_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(vkflow_cli ${cli_sources})
set_target_properties(vkflow_cli PROPERTIES OUTPUT_NAME vkflow)
target_link_libraries(vkflow_cli PRIVATE vkflow_io_static vkflow_static opencv_core opencv_imgproc
                      opencv_videoio nlohmann_json::nlohmann_json vkflow_warnings)
# The tool's own headers (cli/cli_*.hpp); everything else comes from include/vkflow.
# Checkpoints given as weights are converted with convert.py: installed beside the tool, or
# the source tree's in a build tree.
target_compile_definitions(vkflow_cli PRIVATE
                           VKFLOW_SOURCE_CONVERTER="${PROJECT_SOURCE_DIR}/weights/convert.py")
target_include_directories(vkflow_cli PRIVATE ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
install(TARGETS vkflow_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${PROJECT_SOURCE_DIR}/weights/convert.py DESTINATION ${CMAKE_INSTALL_DATADIR}/vkflow)
