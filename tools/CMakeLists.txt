# The command-line tool `tierflow` (devices, render, view, ...) and the libFuzzer targets (fuzz/).
add_executable(tierflow_cli cli/tierflow_main.cpp cli/cli_common.cpp
  cli/command_devices.cpp
  cli/command_render.cpp
  cli/command_project_k.cpp
  cli/command_tetrahedralize.cpp
  cli/command_mumford_shah.cpp
  cli/command_view.cpp)
set_target_properties(tierflow_cli PROPERTIES OUTPUT_NAME tierflow)
target_link_libraries(tierflow_cli PRIVATE tierflow_lib tierflow_view CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(tierflow_cli PRIVATE ${PROJECT_SOURCE_DIR})
if(TIERFLOW_MPI)
  target_sources(tierflow_cli PRIVATE cli/command_render_mpi.cpp cli/command_bench_mpi.cpp)
  target_link_libraries(tierflow_cli PRIVATE tierflow_mpi)
endif()
install(TARGETS tierflow_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
# `tierflow view`: the server, its page and its encoders (tools/view/).
add_subdirectory(view)
# `tierflow bench` and `tierflow tune`, their optional peers (StarPU, VTK).
include(bench/bench.cmake)

if(TIERFLOW_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "TIERFLOW_FUZZ needs clang (libFuzzer): configure with CXX=clang++")
  endif()
  # One libFuzzer target per parser (tests/fuzz/README.md: corpora, the CI run, the long runs).
  set(tierflow_fuzz_targets
    fuzz_volume_headers fuzz_vti fuzz_nifti fuzz_mesh_vtu fuzz_mesh_vtk fuzz_npy fuzz_png
    fuzz_scene fuzz_transfer_function fuzz_tuning)
  foreach(target IN LISTS tierflow_fuzz_targets)
    add_executable(${target} fuzz/${target}.cpp)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer,address,undefined)
    target_link_libraries(${target} PRIVATE tierflow_lib ZLIB::ZLIB)
    target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  endforeach()
  add_custom_target(fuzz_targets DEPENDS ${tierflow_fuzz_targets})
  # Writes the seed corpus's binary files (tests/fuzz/corpus) with the project's own writers.
  add_executable(fuzz_make_seeds fuzz/make_seeds.cpp)
  target_link_libraries(fuzz_make_seeds PRIVATE tierflow_lib ZLIB::ZLIB VTK::CommonCore VTK::CommonDataModel VTK::IOXML VTK::IOLegacy)
  target_include_directories(fuzz_make_seeds PRIVATE ${PROJECT_SOURCE_DIR})
endif()

# Dispatcher microbenchmark: cost of a generation and packages per second.
add_executable(tierflow_bench_dispatcher bench/bench_dispatcher.cpp bench/bench_report.cpp cli/cli_common.cpp)
target_link_libraries(tierflow_bench_dispatcher PRIVATE tierflow_lib CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(tierflow_bench_dispatcher PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(tierflow_bench_dispatcher PRIVATE TIERFLOW_BENCH_STANDALONE=1)

# Global illumination benchmark: packages vs sweep over image sizes (thesis tables 6.1, 6.2).
add_executable(tierflow_bench_illumination bench/bench_illumination_main.cpp bench/bench_illumination.cpp bench/bench_report.cpp cli/cli_common.cpp)
target_link_libraries(tierflow_bench_illumination PRIVATE tierflow_lib CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(tierflow_bench_illumination PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(tierflow_bench_illumination PRIVATE ${tierflow_bench_definitions})

# PBVR benchmark: time per frame over regrouping modes and chunk sizes.
add_executable(tierflow_bench_pbvr bench/bench_pbvr_main.cpp bench/bench_pbvr.cpp bench/bench_report.cpp cli/cli_common.cpp)
target_link_libraries(tierflow_bench_pbvr PRIVATE tierflow_lib CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(tierflow_bench_pbvr PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(tierflow_bench_pbvr PRIVATE ${tierflow_bench_definitions})

# Dykstra projection and Mumford-Shah solver benchmark (thesis 6.4, table 6.6; issue 5).
add_executable(tierflow_bench_dykstra bench/bench_dykstra.cpp bench/bench_report.cpp cli/cli_common.cpp)
target_link_libraries(tierflow_bench_dykstra PRIVATE tierflow_lib CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(tierflow_bench_dykstra PRIVATE ${PROJECT_SOURCE_DIR})
target_compile_definitions(tierflow_bench_dykstra PRIVATE TIERFLOW_BENCH_DYKSTRA_MAIN=1 ${tierflow_bench_definitions})

# Tier one over device sets: time per frame, speed-up, shares, merge time (issue 7).
add_executable(tierflow_bench_multidevice bench/bench_multidevice.cpp)
target_link_libraries(tierflow_bench_multidevice PRIVATE tierflow_lib)
target_include_directories(tierflow_bench_multidevice PRIVATE ${PROJECT_SOURCE_DIR})

# The device's limits: copy/stream bandwidth, launch floor, sampling rates (issue 6).
add_executable(tierflow_bench_limits bench/bench_limits.cpp)
target_link_libraries(tierflow_bench_limits PRIVATE tierflow_dispatcher)
target_include_directories(tierflow_bench_limits PRIVATE ${PROJECT_SOURCE_DIR})
