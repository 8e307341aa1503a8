cmake_minimum_required(VERSION 3.25)
project(tierflow VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Dynamically scheduled OpenCL work for scientific visualization")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(TIERFLOW_BUILD_TESTS "Build the doctest suite" ON)
option(TIERFLOW_SANITIZE "Build with -fsanitize=address,undefined" OFF)
option(TIERFLOW_FUZZ "Build libFuzzer targets (needs clang >= 15)" OFF)

add_compile_options(-Wall -Wextra)
if(TIERFLOW_FUZZ)
  # Coverage feedback must come from the parsers in the library, not only from the fuzz driver.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined)
  add_link_options(-fsanitize=address,undefined)
endif()
if(TIERFLOW_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
# Installed binaries find the installed libraries wherever the prefix is.
set(CMAKE_INSTALL_RPATH "$ORIGIN/../${CMAKE_INSTALL_LIBDIR};$ORIGIN")
include(cmake/EmbedKernels.cmake)

find_package(OpenCL REQUIRED)
find_package(glm REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenEXR REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(CLI11 REQUIRED)
find_package(VTK REQUIRED COMPONENTS CommonCore CommonDataModel IOImage IOXML IOLegacy)
# MPI ranks as tier one's outer level (host/mpi/, README "Running under MPI"): on by default
# where CMake's FindMPI finds MPI for C++, off elsewhere, so a machine without MPI builds as before.
find_package(MPI COMPONENTS CXX QUIET)
option(TIERFLOW_MPI "Build the MPI rank layer: tierflow render under mpirun" ${MPI_CXX_FOUND})
if(TIERFLOW_MPI AND NOT MPI_CXX_FOUND)
  message(FATAL_ERROR "TIERFLOW_MPI=ON but no MPI for C++ was found (Debian: libopenmpi-dev openmpi-bin)")
endif()

add_subdirectory(cl)
add_subdirectory(dispatcher)
add_subdirectory(host)
add_subdirectory(tools)

if(TIERFLOW_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# Installed package: headers, libraries and a CMake config with one component per library, so
# that find_package(tierflow COMPONENTS dispatcher) + tierflow::dispatcher needs OpenCL alone and
# find_package(tierflow) + tierflow::tierflow (the algorithms) also glm (cmake/tierflowConfig.cmake.in).
include(CMakePackageConfigHelpers)
install(EXPORT tierflowDispatcherTargets NAMESPACE tierflow::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tierflow)
install(EXPORT tierflowTargets NAMESPACE tierflow::
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tierflow)
configure_package_config_file(cmake/tierflowConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/tierflowConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tierflow)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/tierflowConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/tierflowConfig.cmake
              ${CMAKE_CURRENT_BINARY_DIR}/tierflowConfigVersion.cmake
        DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/tierflow)
