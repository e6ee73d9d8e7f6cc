# cmake -DBUILD_DIR=... -DSOURCE_DIR=... -DWORK_DIR=... -DPYTHON=... -DWEIGHTS=... -P install_test.cmake
# Installs vkflow into WORK_DIR/prefix, configures and builds SOURCE_DIR/examples against it as
# an outside project (find_package(vkflow) only), and runs both examples on a generated pair.
cmake_minimum_required(VERSION 3.25)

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
          lib/cmake/vkflow/vkflowConfig.cmake lib/pkgconfig/vkflow.pc)
  if(NOT EXISTS ${prefix}/${f})
    message(FATAL_ERROR "not installed: ${f}")
  endif()
endforeach()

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
  run(${C_COMPILER} -std=c99 ${SOURCE_DIR}/tests/api/c_api_test.c -o ${WORK_DIR}/c_api_test
      ${flags} -lm -Wl,-rpath,${libdir})
  run(${WORK_DIR}/c_api_test ${WEIGHTS} ${BUILD_DIR}/golden/raft_small_128x160.safetensors)
endif()

# Outside project: nothing of the build tree is visible, only the prefix.
run(${CMAKE_COMMAND} -S ${SOURCE_DIR}/examples -B ${WORK_DIR}/examples -G Ninja
    -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH=${prefix})
run(${CMAKE_COMMAND} --build ${WORK_DIR}/examples -j2)

# A small textured pair, the second shifted by (3, -2) pixels.
run(${PYTHON} -c "
import numpy as np, cv2
rng = np.random.RandomState(7)
base = cv2.resize(rng.randint(0, 256, (40, 48, 3)).astype(np.uint8), (176, 144), interpolation=cv2.INTER_CUBIC)
cv2.imwrite('${WORK_DIR}/a.png', base[8:136, 8:168])
cv2.imwrite('${WORK_DIR}/b.png', base[10:138, 5:165])
")
run(${WORK_DIR}/examples/flow_pair/flow_pair ${WEIGHTS} ${WORK_DIR}/a.png ${WORK_DIR}/b.png 4)
if(NOT last_output MATCHES "mean flow")
  message(FATAL_ERROR "flow_pair printed: ${last_output}")
endif()
run(${WORK_DIR}/examples/flow_pair/flow_pair_static ${WEIGHTS} ${WORK_DIR}/a.png ${WORK_DIR}/b.png 4)
if(NOT last_output MATCHES "mean flow")
  message(FATAL_ERROR "flow_pair_static printed: ${last_output}")
endif()
run(${WORK_DIR}/examples/shared_device/shared_device ${WEIGHTS})
if(NOT last_output MATCHES "flow on the application's device")
  message(FATAL_ERROR "shared_device printed: ${last_output}")
endif()
message(STATUS "install test passed")
