# Installs the built tree into a scratch prefix, then configures, builds and runs the consumer
# project in this folder against it, as another project would use tierflow.
#   cmake -DBUILD_DIR=<tierflow build> -DWORK_DIR=<scratch> -DSOURCE_DIR=<tests/install>
#         [-DEXAMPLE_DEVICES=cpu -DEXAMPLE_DEVICE_COUNT=2] -P run_install_test.cmake
# ctest runs it under POCL_DEVICES="pthread pthread" with EXAMPLE_DEVICES=cpu and
# EXAMPLE_DEVICE_COUNT=2, so that the example's splittable event runs on two devices.
cmake_minimum_required(VERSION 3.25)

foreach(var BUILD_DIR WORK_DIR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "run_install_test.cmake: pass -D${var}=...")
  endif()
endforeach()
if(NOT DEFINED SOURCE_DIR)
  get_filename_component(SOURCE_DIR ${CMAKE_CURRENT_LIST_FILE} DIRECTORY)
endif()

if(NOT DEFINED EXAMPLE_DEVICES)
  set(EXAMPLE_DEVICES "")
endif()
if(NOT DEFINED EXAMPLE_DEVICE_COUNT)
  set(EXAMPLE_DEVICE_COUNT 1)
endif()

set(prefix ${WORK_DIR}/prefix)
set(consumer_build ${WORK_DIR}/build)
set(full_build ${WORK_DIR}/build_full)
set(refused_build ${WORK_DIR}/build_refused)
# A fresh prefix each time, so that nothing from an earlier install hides a missing file.
file(REMOVE_RECURSE ${prefix} ${consumer_build} ${full_build} ${refused_build})

function(step name)
  execute_process(COMMAND ${ARGN} RESULT_VARIABLE result OUTPUT_VARIABLE output ERROR_VARIABLE output)
  if(NOT result EQUAL 0)
    message(FATAL_ERROR "install test: ${name} failed (${result}):\n${output}")
  endif()
  message(STATUS "install test: ${name} ok")
  set(step_output "${output}" PARENT_SCOPE)
endfunction()

# The consumer is built like the tree: same compiler and build type, and with the sanitizers
# when the tree has them (an ASan library needs the ASan runtime loaded first, by the program).
function(cached_value name out)
  set(value "")
  if(EXISTS ${BUILD_DIR}/CMakeCache.txt)
    file(STRINGS ${BUILD_DIR}/CMakeCache.txt line REGEX "^${name}:[A-Z]+=")
    if(line MATCHES "^[^=]*=(.*)$")
      set(value "${CMAKE_MATCH_1}")
    endif()
  endif()
  set(${out} "${value}" PARENT_SCOPE)
endfunction()

cached_value(CMAKE_BUILD_TYPE build_type)
if(build_type STREQUAL "")
  set(build_type Release)
endif()
set(consumer_options -DCMAKE_BUILD_TYPE=${build_type})
cached_value(CMAKE_CXX_COMPILER cxx_compiler)
if(NOT cxx_compiler STREQUAL "")
  list(APPEND consumer_options -DCMAKE_CXX_COMPILER=${cxx_compiler})
endif()
cached_value(TIERFLOW_SANITIZE sanitize)
if(sanitize)
  list(APPEND consumer_options "-DCMAKE_CXX_FLAGS=-fsanitize=address,undefined -fno-omit-frame-pointer"
       "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined")
endif()

step("cmake --install" ${CMAKE_COMMAND} --install ${BUILD_DIR} --prefix ${prefix})
file(GLOB_RECURSE configs ${prefix}/*/tierflowConfig.cmake)
if(NOT configs)
  message(FATAL_ERROR "install test: cmake --install put no tierflowConfig.cmake under ${prefix}")
endif()
# The dispatcher's front door, its queue words and device-side API are public; the engine in
# detail/ is not.
set(include_root ${prefix}/include/tierflow)
foreach(public dispatcher/dispatcher.h dispatcher/per_device.h dispatcher/queue_layout.h dispatcher/dispatcher_queue.cl)
  if(NOT EXISTS ${include_root}/${public})
    message(FATAL_ERROR "install test: ${public} is not installed under ${include_root}")
  endif()
endforeach()
file(GLOB_RECURSE internals ${include_root}/dispatcher/detail/* ${include_root}/*.cl.h
     ${include_root}/host/io/*_support.h ${include_root}/host/io/vtk_messages.h)
if(internals)
  message(FATAL_ERROR "install test: internals installed: ${internals}")
endif()
file(READ ${include_root}/dispatcher/dispatcher_queue.cl device_api)
foreach(expected "Do not #include this file" "inline bool tf_reserve(" "#define TF_FOR_EACH_PACKAGE" "#define TF_COUNTER_WORDS")
  string(FIND "${device_api}" "${expected}" at)
  if(at EQUAL -1)
    message(FATAL_ERROR "install test: the installed dispatcher_queue.cl lacks '${expected}'")
  endif()
endforeach()
# Every installed header includes only what is installed beside it (nothing internal leaks
# through an #include), and the dispatcher's headers need no glm.
file(GLOB_RECURSE installed_headers RELATIVE ${include_root} ${include_root}/*.h)
foreach(header IN LISTS installed_headers)
  file(STRINGS ${include_root}/${header} includes REGEX "^#include \"")
  foreach(line IN LISTS includes)
    string(REGEX REPLACE "^#include \"([^\"]+)\".*" "\\1" included "${line}")
    if(NOT EXISTS ${include_root}/${included})
      message(FATAL_ERROR "install test: installed ${header} includes \"${included}\", which is not installed")
    endif()
  endforeach()
  if(header MATCHES "^dispatcher/")
    file(STRINGS ${include_root}/${header} glm_includes REGEX "^#include <glm")
    if(glm_includes)
      message(FATAL_ERROR "install test: ${header} includes glm, which tierflow::dispatcher does not require")
    endif()
  endif()
endforeach()

# The README's "Writing a procedure" example is the example's code, word for word.
file(READ ${SOURCE_DIR}/example.cpp example_text)
string(REGEX MATCH "// README example begin\n(.*)// README example end" example_block "${example_text}")
file(READ ${SOURCE_DIR}/../../README.md readme_text)
string(FIND "${readme_text}" "${CMAKE_MATCH_1}" readme_at)
if(NOT example_block OR readme_at EQUAL -1)
  message(FATAL_ERROR "install test: README.md does not hold the code between the README markers of "
                      "tests/install/example.cpp word for word; copy it into \"Writing a procedure\"")
endif()

# tierflow::dispatcher alone needs no glm: configured with glm unfindable, the dispatcher-only
# consumer builds and runs, while the full library is refused for want of glm (so that the
# setting demonstrably hides glm).
set(no_glm -DCMAKE_DISABLE_FIND_PACKAGE_glm=ON -Dglm_DIR=/nonexistent)
step("configure dispatcher-only consumer without glm" ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${consumer_build}
     -DCMAKE_PREFIX_PATH=${prefix} ${consumer_options} ${no_glm})
step("build dispatcher-only consumer" ${CMAKE_COMMAND} --build ${consumer_build})
step("run example on '${EXAMPLE_DEVICES}', expecting ${EXAMPLE_DEVICE_COUNT} device(s)"
     ${consumer_build}/example "${EXAMPLE_DEVICES}" ${EXAMPLE_DEVICE_COUNT})
message(STATUS "${step_output}")
execute_process(COMMAND ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${refused_build} -DCMAKE_PREFIX_PATH=${prefix}
                        ${consumer_options} ${no_glm} -DTIERFLOW_EXAMPLE_FULL=ON
                RESULT_VARIABLE refused_result OUTPUT_VARIABLE refused_output ERROR_VARIABLE refused_output)
if(refused_result EQUAL 0 OR NOT refused_output MATCHES "glm")
  message(FATAL_ERROR "install test: the full library was configured without glm (or failed for another "
                      "reason), so the glm-free check above proves nothing:\n${refused_output}")
endif()
message(STATUS "install test: full library refused without glm ok")

step("configure full-library consumer" ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${full_build}
     -DCMAKE_PREFIX_PATH=${prefix} ${consumer_options} -DTIERFLOW_EXAMPLE_FULL=ON)
step("build full-library consumer" ${CMAKE_COMMAND} --build ${full_build} --target full_library)
step("run full_library" ${full_build}/full_library)
message(STATUS "${step_output}")
# The installed tool must start from the prefix alone (its libraries found through its RUNPATH).
file(GLOB installed_tool ${prefix}/bin/tierflow)
if(installed_tool)
  step("run installed tierflow devices" ${installed_tool} devices)
endif()
