# The algorithms' host side: volumes, transfer functions, cameras, images, scenes, and the
# drivers that run the kernels in cl/ through the dispatcher.
add_library(tierflow_lib SHARED)
# One folder per wing; dependencies run one way: core, io, the algorithms (illumination may use
# raycast, mumford_shah uses dykstra), then scene on top (tests/test_layering checks it).
foreach(wing core io raycast illumination pbvr dykstra mumford_shah scene)
  add_subdirectory(${wing})
endforeach()
add_dependencies(tierflow_lib tierflow_host_kernels)
# The MPI wing is a library of its own on top of the others, so tierflow_lib stays free of MPI.
if(TIERFLOW_MPI)
  add_subdirectory(mpi)
endif()
set_target_properties(tierflow_lib PROPERTIES EXPORT_NAME tierflow OUTPUT_NAME tierflow
                      VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR})
target_include_directories(tierflow_lib
  PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/tierflow>
  PRIVATE ${PROJECT_BINARY_DIR}/generated)
target_link_libraries(tierflow_lib
  PUBLIC tierflow_dispatcher glm::glm
  PRIVATE nlohmann_json::nlohmann_json OpenEXR::OpenEXR PNG::PNG ZLIB::ZLIB
          VTK::CommonCore VTK::CommonDataModel VTK::IOImage VTK::IOXML VTK::IOLegacy)

# Where host/scene/device_tuning.cpp looks for data/tuning when TIERFLOW_TUNING and TIERFLOW_DATA are unset.
set_source_files_properties(scene/device_tuning.cpp PROPERTIES COMPILE_DEFINITIONS
  "TIERFLOW_INSTALLED_TUNING_DIR=\"${CMAKE_INSTALL_FULL_DATADIR}/tierflow/tuning\";TIERFLOW_SOURCE_TUNING_DIR=\"${PROJECT_SOURCE_DIR}/data/tuning\"")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/data/tuning/ DESTINATION ${CMAKE_INSTALL_DATADIR}/tierflow/tuning)

install(TARGETS tierflow_lib EXPORT tierflowTargets
        LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
# Not the io wing's helpers of its own readers and writers: they include libpng and VTK headers,
# which the installed package does not provide; not the MPI wing, whose library stays in the build.
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/tierflow/host
        FILES_MATCHING PATTERN "*.h"
        PATTERN "*_support.h" EXCLUDE PATTERN "vtk_messages.h" EXCLUDE
        PATTERN "mpi" EXCLUDE)  # tierflow_mpi is not installed (yet): the command line links it
