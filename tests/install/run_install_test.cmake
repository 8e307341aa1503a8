# Installs the built tree into a scratch prefix, then configures, builds and runs the consumer
# project in this folder against it, as another project would use tierflow.
#   cmake -DBUILD_DIR=<tierflow build> -DWORK_DIR=<scratch> -DSOURCE_DIR=<tests/install> -P run_install_test.cmake
cmake_minimum_required(VERSION 3.25)

foreach(var BUILD_DIR WORK_DIR)
  if(NOT DEFINED ${var})
    message(FATAL_ERROR "run_install_test.cmake: pass -D${var}=...")
  endif()
endforeach()
if(NOT DEFINED SOURCE_DIR)
  get_filename_component(SOURCE_DIR ${CMAKE_CURRENT_LIST_FILE} DIRECTORY)
endif()

set(prefix ${WORK_DIR}/prefix)
set(consumer_build ${WORK_DIR}/build)
# A fresh prefix each time, so that nothing from an earlier install hides a missing file.
file(REMOVE_RECURSE ${prefix} ${consumer_build})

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
# The dispatcher's front door and its queue words are public; the engine in detail/ is not.
file(GLOB_RECURSE front_door ${prefix}/*/tierflow/dispatcher/dispatcher.h)
file(GLOB_RECURSE queue_words ${prefix}/*/tierflow/dispatcher/queue_layout.h)
file(GLOB_RECURSE internals ${prefix}/*/tierflow/dispatcher/detail/*)
if(NOT front_door OR NOT queue_words OR internals)
  message(FATAL_ERROR "install test: expected dispatcher/dispatcher.h and queue_layout.h installed and "
                      "nothing of dispatcher/detail/, found '${front_door}' '${queue_words}' '${internals}'")
endif()

step("configure consumer" ${CMAKE_COMMAND} -S ${SOURCE_DIR} -B ${consumer_build}
     -DCMAKE_PREFIX_PATH=${prefix} ${consumer_options})
step("build consumer" ${CMAKE_COMMAND} --build ${consumer_build})
step("run example" ${consumer_build}/example)
message(STATUS "${step_output}")
# The installed tool must start from the prefix alone (its libraries found through its RUNPATH).
file(GLOB installed_tool ${prefix}/bin/tierflow)
if(installed_tool)
  step("run installed tierflow devices" ${installed_tool} devices)
endif()
