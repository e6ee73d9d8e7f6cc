# The Python package `vkflow` (python/vkflow/*.py + the pybind11 extension vkflow._vkflow, from
# python/src/module.cpp): a client of the public C++ API and the io library, like the CLI.
#
# The build tree holds an importable package at ${PROJECT_BINARY_DIR}/python/vkflow (the .py
# files copied next to the extension), so PYTHONPATH=${PROJECT_BINARY_DIR}/python imports it.
# The extension links the static core and io libraries, so it needs no libvkflow*.so at run
# time (OpenCV and the Vulkan loader come from the system).
set(vkflow_python_package ${PROJECT_BINARY_DIR}/python/vkflow)
file(GLOB vkflow_python_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/vkflow/*.py)

# NO_EXTRAS: no LTO or stripping (the static libraries are not LTO objects; a plain link is quick).
pybind11_add_module(vkflow_python MODULE NO_EXTRAS ${CMAKE_CURRENT_SOURCE_DIR}/src/module.cpp)
target_link_libraries(vkflow_python PRIVATE vkflow_io_static vkflow_static vkflow_warnings)
target_include_directories(vkflow_python PRIVATE ${PROJECT_SOURCE_DIR}/include)
set_target_properties(vkflow_python PROPERTIES OUTPUT_NAME _vkflow
                                               LIBRARY_OUTPUT_DIRECTORY ${vkflow_python_package})
# The .py files, copied whenever one changes (a dependency of the extension's target, so that
# building vkflow_python always leaves a complete, current package).
set(vkflow_python_copies)
foreach(source ${vkflow_python_sources})
  get_filename_component(name ${source} NAME)
  add_custom_command(OUTPUT ${vkflow_python_package}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy ${source} ${vkflow_python_package}/${name}
                     DEPENDS ${source})
  list(APPEND vkflow_python_copies ${vkflow_python_package}/${name})
endforeach()
add_custom_target(vkflow_python_files DEPENDS ${vkflow_python_copies})
add_dependencies(vkflow_python vkflow_python_files)

# `cmake --install build [--component python]` puts the package under
# <prefix>/${VKFLOW_PYTHON_INSTALL_DIR}; that folder goes on PYTHONPATH (python/README.md).
set(VKFLOW_PYTHON_INSTALL_DIR
    "lib/python${Python_VERSION_MAJOR}.${Python_VERSION_MINOR}/site-packages"
    CACHE STRING "Where `cmake --install` puts the vkflow Python package (relative to the prefix)")
install(TARGETS vkflow_python LIBRARY DESTINATION ${VKFLOW_PYTHON_INSTALL_DIR}/vkflow
        COMPONENT python)
install(FILES ${vkflow_python_sources} DESTINATION ${VKFLOW_PYTHON_INSTALL_DIR}/vkflow
        COMPONENT python)
