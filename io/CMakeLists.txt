# The io library: images, flow files, colour coding, metrics, data-set readers, camera models
# and fisheye conversion (include/vkflow/io.hpp, namespace vkflow::io). It is the only library
# that links OpenCV, so an application that needs just the engine (libvkflow) never does.
# libvkflow_io.so (vkflow_io, alias vkflow::io) and libvkflow_io.a (vkflow_io_static) are built
# from the same objects and link the core library of the same kind.
include(GNUInstallDirs)

set(vkflow_io_opencv opencv_core opencv_imgproc opencv_imgcodecs)

file(GLOB io_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vkflow_io_objects OBJECT ${io_sources})
# ${PROJECT_SOURCE_DIR}: the library's own internal headers (io/camera_checks.hpp).
target_include_directories(vkflow_io_objects PRIVATE ${PROJECT_SOURCE_DIR}/include
                                                     ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
# Eigen and nlohmann_json are header-only and used inside the .cpp files only.
target_link_libraries(vkflow_io_objects PRIVATE ${vkflow_io_opencv} Eigen3::Eigen
                      nlohmann_json::nlohmann_json vkflow_warnings)

add_library(vkflow_io SHARED $<TARGET_OBJECTS:vkflow_io_objects>)
add_library(vkflow_io_static STATIC $<TARGET_OBJECTS:vkflow_io_objects>)
add_library(vkflow::io ALIAS vkflow_io)
add_library(vkflow::io_static ALIAS vkflow_io_static)
# The public headers need only the core's (vkflow/error.hpp), so OpenCV stays a private,
# link-only dependency.
target_link_libraries(vkflow_io PUBLIC vkflow_shared PRIVATE ${vkflow_io_opencv})
target_link_libraries(vkflow_io_static PUBLIC vkflow_static PRIVATE ${vkflow_io_opencv})
set_target_properties(vkflow_io vkflow_io_static PROPERTIES OUTPUT_NAME vkflow_io)
set_target_properties(vkflow_io PROPERTIES EXPORT_NAME io)
set_target_properties(vkflow_io_static PROPERTIES EXPORT_NAME io_static)
# Only vkflow::io is exported from the shared library, as for the core (api/exports.map).
set(vkflow_io_exports ${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
target_link_options(vkflow_io PRIVATE -Wl,--version-script=${vkflow_io_exports}
                    -Wl,--no-undefined)
set_target_properties(vkflow_io PROPERTIES VERSION ${PROJECT_VERSION}
                                           SOVERSION ${PROJECT_VERSION_MAJOR}
                                           LINK_DEPENDS ${vkflow_io_exports})

# Install: the libraries in their own export set, read by vkflowConfig.cmake only when the io
# component is requested (find_package(vkflow COMPONENTS io)); headers; pkg-config vkflow-io.
install(TARGETS vkflow_io vkflow_io_static EXPORT vkflowIoTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${PROJECT_SOURCE_DIR}/include/vkflow/io.hpp
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/vkflow)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/include/vkflow/io/
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/vkflow/io FILES_MATCHING PATTERN "*.hpp")
install(EXPORT vkflowIoTargets NAMESPACE vkflow::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/vkflow)
configure_file(vkflow-io.pc.in ${CMAKE_CURRENT_BINARY_DIR}/vkflow-io.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vkflow-io.pc
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
