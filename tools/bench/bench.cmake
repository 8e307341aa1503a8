# The benchmark suite of `tierflow bench` and `tierflow tune` (included from tools/CMakeLists.txt, so paths are relative to tools/):
# the metadata every result file carries, the optional peers (StarPU in-process, VTK's CPU ray
# caster in a binary of its own), and the algorithm benchmarks of the other components when
# their headers exist.

# The git revision, recorded in every result file, is refreshed at every build (the header is
# rewritten only when it changed).
set(tierflow_revision_header ${CMAKE_CURRENT_BINARY_DIR}/generated/tierflow_git_revision.h)
add_custom_target(tierflow_git_revision
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUTPUT=${tierflow_revision_header}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/bench/git_revision.cmake
  BYPRODUCTS ${tierflow_revision_header}
  COMMENT "Recording the git revision for benchmark results")
set(tierflow_bench_definitions
    TIERFLOW_BUILD_TYPE="$<CONFIG>"
    TIERFLOW_SOURCE_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
# Every target of this folder that compiles bench_report.cpp (the standalone benchmarks too,
# whichever file declares them) gets the revision header and the build type, once all are defined.
function(tierflow_bench_targets)
  get_property(targets DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} PROPERTY BUILDSYSTEM_TARGETS)
  foreach(target IN LISTS targets)
    get_target_property(sources ${target} SOURCES)
    if(sources MATCHES "(^|;|/)bench_report\\.cpp(;|$)")
      add_dependencies(${target} tierflow_git_revision)
      target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
      target_compile_definitions(${target} PRIVATE ${tierflow_bench_definitions})
    endif()
  endforeach()
endfunction()
cmake_language(DEFER CALL tierflow_bench_targets)
target_sources(tierflow_cli PRIVATE cli/command_bench.cpp cli/command_tune.cpp bench/bench_report.cpp
                                    bench/bench_dispatcher.cpp bench/bench_raycast.cpp bench/bench_budget.cpp)

# StarPU (Debian's libstarpu-dev, `tools/setup.sh bench`): optional, found through pkg-config.
find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  pkg_check_modules(STARPU QUIET IMPORTED_TARGET starpu-1.3)
endif()
if(STARPU_FOUND)
  message(STATUS "tierflow bench: StarPU ${STARPU_VERSION} found, the starpu suite is built")
  target_sources(tierflow_cli PRIVATE bench/bench_starpu.cpp)
  target_link_libraries(tierflow_cli PRIVATE PkgConfig::STARPU)
  target_compile_definitions(tierflow_cli PRIVATE TIERFLOW_HAVE_STARPU=1)
else()
  message(STATUS "tierflow bench: StarPU (pkg-config starpu-1.3) not found, the starpu suite says \"not built\"")
endif()

# The other components' benchmarks, each `int tierflow::bench::run<Name>Benchmark(int, char **)`
# in tools/bench_<name>.h, linked in when that header exists.
foreach(peer illumination pbvr dykstra)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/bench/bench_${peer}.h)
    string(TOUPPER ${peer} peer_upper)
    target_sources(tierflow_cli PRIVATE bench/bench_${peer}.cpp)
    target_compile_definitions(tierflow_cli PRIVATE TIERFLOW_HAVE_BENCH_${peer_upper}=1)
  endif()
endforeach()

# VTK's fixed-point CPU ray caster against tierflow's on the same inputs. VTK's render window
# needs an X display (Debian's VTK has neither OSMesa nor EGL), so it is its own binary, which
# `tierflow bench` runs under xvfb-run when there is no display.
# VTK's targets were imported at the top level (CMakeLists.txt) without the rendering modules; the
# libraries those modules link (X11, GLEW) must then be visible there too, so import them globally.
find_package(X11 QUIET)
find_package(GLEW QUIET)
if(TARGET X11::X11 AND TARGET GLEW::GLEW)
  foreach(dependency X11::X11 GLEW::GLEW)
    get_target_property(already_global ${dependency} IMPORTED_GLOBAL)
    if(NOT already_global)
      set_target_properties(${dependency} PROPERTIES IMPORTED_GLOBAL TRUE)
    endif()
  endforeach()
  find_package(VTK QUIET COMPONENTS RenderingCore RenderingVolume RenderingOpenGL2 RenderingVolumeOpenGL2)
endif()
if(TARGET VTK::RenderingVolume AND TARGET VTK::RenderingOpenGL2)
  add_executable(tierflow_bench_vtk_raycast bench/bench_vtk_raycast.cpp bench/bench_report.cpp bench/bench_raycast.cpp
                 cli/cli_common.cpp)
  target_link_libraries(tierflow_bench_vtk_raycast PRIVATE tierflow_lib CLI11::CLI11 nlohmann_json::nlohmann_json
                        VTK::CommonCore VTK::CommonDataModel VTK::RenderingCore VTK::RenderingVolume
                        VTK::RenderingOpenGL2 VTK::RenderingVolumeOpenGL2)
  target_include_directories(tierflow_bench_vtk_raycast PRIVATE ${PROJECT_SOURCE_DIR})
  vtk_module_autoinit(TARGETS tierflow_bench_vtk_raycast MODULES VTK::RenderingOpenGL2 VTK::RenderingVolumeOpenGL2)
  add_dependencies(tierflow_cli tierflow_bench_vtk_raycast)
endif()
