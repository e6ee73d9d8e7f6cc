# The core library: the C++ and C APIs with the runtime, RAFT and shader libraries folded in, as
# libvkflow.so (vkflow_shared, alias vkflow::vkflow) and libvkflow.a (vkflow_static). Its public
# headers need Vulkan and the standard library only, and it links no OpenCV (images and files
# are the io library's, io/). Also here: the install rules, the CMake package config (for both
# libraries) and pkg-config file, and the default weights.
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(vkflow_generated_include ${CMAKE_CURRENT_BINARY_DIR}/include)
configure_file(version.h.in ${vkflow_generated_include}/vkflow/version.h @ONLY)

file(GLOB api_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(vkflow_api_objects OBJECT ${api_sources})
target_include_directories(vkflow_api_objects PRIVATE ${vkflow_generated_include})
target_link_libraries(vkflow_api_objects PRIVATE vkflow_raft vkflow_warnings)
# Where the engine looks for the default weights: the installed copy, then the source tree's.
set(vkflow_weights_dir ${CMAKE_INSTALL_DATADIR}/vkflow)
target_compile_definitions(vkflow_api_objects PRIVATE
  VKFLOW_DEFAULT_WEIGHTS="${CMAKE_INSTALL_FULL_DATADIR}/vkflow/default.safetensors"
  VKFLOW_SOURCE_WEIGHTS="${PROJECT_SOURCE_DIR}/weights/default.safetensors")

# The internal libraries' objects go into both libraries, so a consumer needs only Vulkan
# (and, for the static library, the threads library).
set(vkflow_objects $<TARGET_OBJECTS:vkflow_api_objects> $<TARGET_OBJECTS:vkflow_runtime>
                   $<TARGET_OBJECTS:vkflow_raft> $<TARGET_OBJECTS:vkflow_shaders>)

add_library(vkflow_shared SHARED ${vkflow_objects})
add_library(vkflow_static STATIC ${vkflow_objects})
add_library(vkflow::vkflow ALIAS vkflow_shared)
add_library(vkflow::vkflow_static ALIAS vkflow_static)
foreach(lib vkflow_shared vkflow_static)
  target_include_directories(${lib} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
                                           $<BUILD_INTERFACE:${vkflow_generated_include}>
                                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_compile_features(${lib} INTERFACE cxx_std_20)
  target_link_libraries(${lib} PUBLIC Vulkan::Vulkan PRIVATE Threads::Threads ${CMAKE_DL_LIBS})
  set_target_properties(${lib} PROPERTIES OUTPUT_NAME vkflow)
endforeach()
set_target_properties(vkflow_shared PROPERTIES EXPORT_NAME vkflow)
set_target_properties(vkflow_static PROPERTIES EXPORT_NAME vkflow_static)
# Only the public API is exported from the shared library; the internals stay private so they
# cannot clash with a host application's symbols.
set(vkflow_exports ${CMAKE_CURRENT_SOURCE_DIR}/exports.map)
target_link_options(vkflow_shared PRIVATE -Wl,--version-script=${vkflow_exports} -Wl,--no-undefined)
set_target_properties(vkflow_shared PROPERTIES VERSION ${PROJECT_VERSION}
                                               SOVERSION ${PROJECT_VERSION_MAJOR}
                                               LINK_DEPENDS ${vkflow_exports})

# Install: libraries, headers, package config (find_package(vkflow) -> vkflow::vkflow; with
# COMPONENTS io also vkflow::io, whose targets io/CMakeLists.txt installs), default weights.
set(vkflow_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/vkflow)
install(TARGETS vkflow_shared vkflow_static EXPORT vkflowTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES ${PROJECT_SOURCE_DIR}/include/vkflow/vkflow.hpp
              ${PROJECT_SOURCE_DIR}/include/vkflow/vkflow.h
              ${PROJECT_SOURCE_DIR}/include/vkflow/error.hpp
              ${PROJECT_SOURCE_DIR}/include/vkflow/device.hpp
              ${PROJECT_SOURCE_DIR}/include/vkflow/types.hpp
              ${vkflow_generated_include}/vkflow/version.h
        DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/vkflow)
install(FILES ${PROJECT_SOURCE_DIR}/weights/default.safetensors DESTINATION ${vkflow_weights_dir})
install(EXPORT vkflowTargets NAMESPACE vkflow:: DESTINATION ${vkflow_cmake_dir})
set(vkflow_default_weights ${vkflow_weights_dir}/default.safetensors)
configure_package_config_file(vkflowConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/vkflowConfig.cmake
                              INSTALL_DESTINATION ${vkflow_cmake_dir}
                              PATH_VARS vkflow_default_weights)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/vkflowConfigVersion.cmake
                                 COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vkflowConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/vkflowConfigVersion.cmake
        DESTINATION ${vkflow_cmake_dir})
configure_file(vkflow.pc.in ${CMAKE_CURRENT_BINARY_DIR}/vkflow.pc @ONLY)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/vkflow.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)
