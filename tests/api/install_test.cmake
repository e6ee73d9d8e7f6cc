# cmake -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... -DPYTHON=... -DWEIGHTS=...
#       [-DC_FLAGS=... -DCXX_FLAGS=... -DLINKER_FLAGS=...] -P install_test.cmake
# Installs vkflow into WORK_DIR/prefix, configures and builds SOURCE_DIR/examples against it as
# an outside project (find_package(vkflow) only) and checks that nothing of OpenCV reaches it
# (no include directory, no library), runs both examples on a generated pair, then does the same
# with examples/flow_files, which uses the io component (find_package(vkflow COMPONENTS io)),
# and checks both pkg-config files. The flags (the build's own, e.g. the sanitizers') go to
# every program it compiles.
cmake_minimum_required(VERSION 3.25)
separate_arguments(c_flags UNIX_COMMAND "${C_FLAGS}")
separate_arguments(linker_flags UNIX_COMMAND "${LINKER_FLAGS}")
set(outside_flags "-DCMAKE_C_FLAGS=${C_FLAGS}" "-DCMAKE_CXX_FLAGS=${CXX_FLAGS}"
                  "-DCMAKE_EXE_LINKER_FLAGS=${LINKER_FLAGS}")

function(run)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE rc OUTPUT_VARIABLE out ERROR_VARIABLE err)
  message(STATUS "${out}")
  if(NOT rc EQUAL 0)
    message(FATAL_ERROR "failed (${rc}): ${ARGN}\n${out}\n${err}")
  endif()
  set(last_output "${out}" PARENT_SCOPE)
endfunction()

file(REMOVE_RECURSE ${WORK_DIR})
file(MAKE_DIRECTORY ${WORK_DIR})
set(prefix ${WORK_DIR}/prefix)
run(${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})
foreach(f include/vkflow/vkflow.hpp include/vkflow/vkflow.h include/vkflow/error.hpp
          include/vkflow/version.h lib/libvkflow.a lib/libvkflow.so
          lib/cmake/vkflow/vkflowConfig.cmake lib/pkgconfig/vkflow.pc
          include/vkflow/io.hpp include/vkflow/io/flow_io.hpp lib/libvkflow_io.a
          lib/libvkflow_io.so lib/cmake/vkflow/vkflowIoTargets.cmake lib/pkgconfig/vkflow-io.pc
          share/vkflow/default.safetensors bin/vkflow)
  if(NOT EXISTS ${prefix}/${f})
    message(FATAL_ERROR "not installed: ${f}")
  endif()
endforeach()

# Fails when `text` mentions OpenCV.
function(expect_no_opencv what text)
  string(TOLOWER "${text}" lower)
  if(lower MATCHES "opencv")
    message(FATAL_ERROR "${what} mentions OpenCV")
  endif()
endfunction()

# The libraries a binary needs (its DT_NEEDED entries).
find_program(READELF readelf REQUIRED)
function(needed_libraries binary)
  run(${READELF} -d ${binary})
  set(last_output "${last_output}" PARENT_SCOPE)
endfunction()

# The core library links no OpenCV, and no installed core header names it.
needed_libraries(${prefix}/lib/libvkflow.so)
expect_no_opencv("libvkflow.so's needed libraries" "${last_output}")
foreach(header vkflow.hpp vkflow.h error.hpp version.h)
  file(READ ${prefix}/include/vkflow/${header} text)
  expect_no_opencv("include/vkflow/${header}" "${text}")
endforeach()
file(READ ${prefix}/lib/cmake/vkflow/vkflowTargets.cmake text)
expect_no_opencv("vkflowTargets.cmake" "${text}")

# The pkg-config file must point at the prefix it was installed to: build the C test with
# nothing but its flags, and run it.
find_program(PKG_CONFIG pkg-config)
find_program(C_COMPILER NAMES cc gcc)
if(PKG_CONFIG AND C_COMPILER)
  set(ENV{PKG_CONFIG_PATH} ${prefix}/lib/pkgconfig)
  run(${PKG_CONFIG} --variable=libdir vkflow)
  string(STRIP "${last_output}" libdir)
  run(${PKG_CONFIG} --cflags --libs vkflow)
  separate_arguments(flags UNIX_COMMAND "${last_output}")
  run(${C_COMPILER} -std=c99 ${c_flags} ${SOURCE_DIR}/tests/api/c_api_test.c
      -o ${WORK_DIR}/c_api_test ${flags} -lm -Wl,-rpath,${libdir} ${linker_flags})
  run(${WORK_DIR}/c_api_test ${WEIGHTS} ${BUILD_DIR}/golden/raft_small_128x160.safetensors)
  run(${PKG_CONFIG} --static --cflags --libs vkflow)
  expect_no_opencv("pkg-config --static vkflow" "${last_output}")
  # vkflow-io: the core's flags plus its own library; OpenCV only for static linking.
  run(${PKG_CONFIG} --cflags --libs vkflow-io)
  if(NOT last_output MATCHES "-lvkflow_io" OR NOT last_output MATCHES "-lvkflow( |$)")
    message(FATAL_ERROR "pkg-config vkflow-io gives: ${last_output}")
  endif()
  run(${PKG_CONFIG} --print-requires-private vkflow-io)
  if(NOT last_output MATCHES "opencv4")
    message(FATAL_ERROR "vkflow-io.pc does not require opencv4 for static linking")
  endif()
endif()

# Outside project: nothing of the build tree is visible, only the prefix.
run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/examples -B ${WORK_DIR}/examples -G Ninja
    -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=${prefix} -DCMAKE_EXPORT_COMPILE_COMMANDS=ON
    ${outside_flags})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/examples -j2)
# The core-only examples compile without an OpenCV include directory and link no OpenCV, the
# static build included (build.ninja holds every compile and link command line).
file(READ ${WORK_DIR}/examples/compile_commands.json text)
expect_no_opencv("the examples' compile commands" "${text}")
file(READ ${WORK_DIR}/examples/build.ninja text)
expect_no_opencv("the examples' build commands" "${text}")
foreach(binary flow_pair/flow_pair flow_pair/flow_pair_static shared_device/shared_device)
  needed_libraries(${WORK_DIR}/examples/${binary})
  expect_no_opencv("${binary}'s needed libraries" "${last_output}")
endforeach()

# A small textured pair, the second shifted by (3, -2) pixels.
run(${PYTHON} -c "
import numpy as np, cv2
rng = np.random.RandomState(7)
base = cv2.resize(rng.randint(0, 256, (40, 48, 3)).astype(np.uint8), (176, 144), interpolation=cv2.INTER_CUBIC)
for ext in ('png', 'ppm'):
    cv2.imwrite('${WORK_DIR}/a.' + ext, base[8:136, 8:168])
    cv2.imwrite('${WORK_DIR}/b.' + ext, base[10:138, 5:165])
")
run(${WORK_DIR}/examples/flow_pair/flow_pair ${WEIGHTS} ${WORK_DIR}/a.ppm ${WORK_DIR}/b.ppm 4)
if(NOT last_output MATCHES "mean flow")
  message(FATAL_ERROR "flow_pair printed: ${last_output}")
endif()
run(${WORK_DIR}/examples/flow_pair/flow_pair_static ${WEIGHTS} ${WORK_DIR}/a.ppm ${WORK_DIR}/b.ppm 4)
if(NOT last_output MATCHES "mean flow")
  message(FATAL_ERROR "flow_pair_static printed: ${last_output}")
endif()
run(${WORK_DIR}/examples/shared_device/shared_device ${WEIGHTS})
if(NOT last_output MATCHES "flow on the application's device")
  message(FATAL_ERROR "shared_device printed: ${last_output}")
endif()

# The io component: an outside project with find_package(vkflow COMPONENTS io), run with the
# default weights the package installed (vkflow_DEFAULT_WEIGHTS).
run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/examples/flow_files -B ${WORK_DIR}/flow_files -G Ninja
    -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=${prefix} ${outside_flags})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/flow_files -j2)
needed_libraries(${WORK_DIR}/flow_files/flow_files)
if(NOT last_output MATCHES "libvkflow_io[.]so")
  message(FATAL_ERROR "flow_files does not link libvkflow_io.so:\n${last_output}")
endif()
run(${WORK_DIR}/flow_files/flow_files ${WORK_DIR}/a.png ${WORK_DIR}/b.png ${WORK_DIR}/ab)
foreach(f ab.flo ab_color.png)
  if(NOT EXISTS ${WORK_DIR}/${f})
    message(FATAL_ERROR "flow_files wrote no ${f}: ${last_output}")
  endif()
endforeach()
run(${WORK_DIR}/flow_files/flow_files_static ${WORK_DIR}/a.png ${WORK_DIR}/b.png
    ${WORK_DIR}/ab_static ${WEIGHTS})
if(NOT EXISTS ${WORK_DIR}/ab_static.flo)
  message(FATAL_ERROR "flow_files_static wrote no ab_static.flo: ${last_output}")
endif()
message(STATUS "install test passed")
