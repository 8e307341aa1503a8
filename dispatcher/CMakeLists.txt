# The runtime: OpenCL objects, devices, program cache, queues, packages and the tiers.
# It depends on OpenCL alone and knows nothing of rendering.
add_library(tierflow_dispatcher SHARED
  build_options.cpp
  cl_error.cpp
  device.cpp
  program_cache.cpp
  device_context.cpp
  graph.cpp
  event.cpp
  detail/generation_engine.cpp
  detail/resident_program.cpp
  executor.cpp
  per_device.cpp
  load_balance.cpp
  run_report.cpp
  tuning_table.cpp)
add_dependencies(tierflow_dispatcher tierflow_dispatcher_kernels)
set_target_properties(tierflow_dispatcher PROPERTIES EXPORT_NAME dispatcher OUTPUT_NAME tierflow_dispatcher
                      VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_compile_definitions(tierflow_dispatcher PUBLIC CL_TARGET_OPENCL_VERSION=120)
target_include_directories(tierflow_dispatcher
  PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/tierflow>
  PRIVATE ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(tierflow_dispatcher PUBLIC OpenCL::OpenCL PRIVATE nlohmann_json::nlohmann_json)

# Its own export set, so that find_package(tierflow COMPONENTS dispatcher) needs OpenCL alone.
install(TARGETS tierflow_dispatcher EXPORT tierflowDispatcherTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/tierflow/dispatcher
        FILES_MATCHING PATTERN "*.h"
        PATTERN "detail" EXCLUDE)  # the engine's internals are no part of the installed API

# The device-side API (what the dispatcher prepends to procedure sources), installed beside the
# headers as dispatcher/dispatcher_queue.cl, to be read and for editors (cmake/WriteDeviceApi.cmake).
set(device_api ${PROJECT_BINARY_DIR}/device_api/dispatcher_queue.cl)
add_custom_command(OUTPUT ${device_api}
  COMMAND ${CMAKE_COMMAND} -DQUEUE_LAYOUT=${CMAKE_CURRENT_SOURCE_DIR}/queue_layout.h
          -DQUEUE_SOURCE=${PROJECT_SOURCE_DIR}/cl/dispatcher_queue.cl -DOUTPUT=${device_api}
          -P ${PROJECT_SOURCE_DIR}/cmake/WriteDeviceApi.cmake
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/queue_layout.h ${PROJECT_SOURCE_DIR}/cl/dispatcher_queue.cl
          ${PROJECT_SOURCE_DIR}/cmake/WriteDeviceApi.cmake
  COMMENT "Writing the installed device API dispatcher_queue.cl" VERBATIM)
add_custom_target(tierflow_device_api ALL DEPENDS ${device_api})
install(FILES ${device_api} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/tierflow/dispatcher)
