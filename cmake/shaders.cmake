# vkflow_embed_shaders(TARGET <name> SOURCES a.comp b.comp ... [VARIANTS "name|file.comp|-DX=1" ...])
# Compiles each compute shader with glslc (Vulkan 1.2, -O) at build time and embeds the
# SPIR-V words in a static library. A shader that fails to compile fails the build.
# The generated header declares one `std::span<const uint32_t> spirv_<stem>()` per shader and
# one `spirv_<name>()` per variant (the same source compiled with extra defines).
function(vkflow_embed_shaders)
  cmake_parse_arguments(ARG "" "TARGET" "SOURCES;VARIANTS" ${ARGN})
  set(gen_dir ${CMAKE_CURRENT_BINARY_DIR}/generated)
  file(MAKE_DIRECTORY ${gen_dir})
  set(header ${gen_dir}/vkflow_spirv.hpp)
  set(source ${gen_dir}/vkflow_spirv.cpp)
  set(decls "")
  set(defs "")
  set(incs "")
  set(jobs "")
  foreach(src ${ARG_SOURCES})
    get_filename_component(stem ${src} NAME_WE)
    list(APPEND jobs "${stem}|${src}|")
  endforeach()
  list(APPEND jobs ${ARG_VARIANTS})
  foreach(job ${jobs})
    string(REPLACE "|" ";" parts "${job}")
    list(GET parts 0 stem)
    list(GET parts 1 src)
    list(LENGTH parts n)
    set(defines "")
    if(n GREATER 2)
      list(GET parts 2 defines_string)
      separate_arguments(defines UNIX_COMMAND "${defines_string}")
    endif()
    set(abs ${CMAKE_CURRENT_SOURCE_DIR}/${src})
    set(inc ${gen_dir}/${stem}.spv.inc)
    add_custom_command(
      OUTPUT ${inc}
      COMMAND Vulkan::glslc --target-env=vulkan1.2 -O -Werror -mfmt=num ${defines}
              -I ${CMAKE_CURRENT_SOURCE_DIR} -MD -MF ${inc}.d -o ${inc} ${abs}
      DEPENDS ${abs}
      DEPFILE ${inc}.d
      COMMENT "glslc ${stem}"
      VERBATIM)
    list(APPEND incs ${inc})
    string(APPEND decls "std::span<const uint32_t> spirv_${stem}();\n")
    string(APPEND defs "std::span<const uint32_t> spirv_${stem}() {\n"
                       "  static const uint32_t words[] = {\n#include \"${stem}.spv.inc\"\n  };\n"
                       "  return words;\n}\n")
  endforeach()
  file(WRITE ${header}.in "#pragma once\n#include <cstdint>\n#include <span>\n"
                         "namespace vkflow::shaders {\n${decls}}\n")
  file(WRITE ${source}.in "#include \"vkflow_spirv.hpp\"\nnamespace vkflow::shaders {\n${defs}}\n")
  configure_file(${header}.in ${header} COPYONLY)
  configure_file(${source}.in ${source} COPYONLY)
  add_library(${ARG_TARGET} STATIC ${source} ${incs})
  target_include_directories(${ARG_TARGET} PUBLIC ${gen_dir})
endfunction()
