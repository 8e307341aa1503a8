# One doctest executable per component, each case registered with ctest.
find_package(doctest REQUIRED)
include(doctest)

# doctest's main and tests/support.h (test executor, data folder, CPU device pair, image metrics).
add_library(tierflow_test_main OBJECT test_main.cpp support.cpp)
target_link_libraries(tierflow_test_main PUBLIC doctest::doctest tierflow_lib)
target_compile_definitions(tierflow_test_main PRIVATE TIERFLOW_TEST_SOURCE_DATA_DIR="${PROJECT_SOURCE_DIR}/data")

function(tierflow_add_test name)
  add_executable(${name} ${ARGN} $<TARGET_OBJECTS:tierflow_test_main>)
  target_link_libraries(${name} PRIVATE tierflow_lib doctest::doctest nlohmann_json::nlohmann_json)
  target_include_directories(${name} PRIVATE ${PROJECT_BINARY_DIR}/generated)
  # PoCL compiles each kernel variant on first use, which takes seconds on two cores.
  doctest_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
                         PROPERTIES TIMEOUT 600 ENVIRONMENT "TIERFLOW_DATA=${PROJECT_SOURCE_DIR}/data")
endfunction()

# Components register their test files below (one line each).

# Installs the tree into a scratch prefix and builds tests/install against it (find_package(tierflow)).
# The example (tierflow::dispatcher alone, configured without glm) runs its splittable event on two PoCL devices.
add_test(NAME install_and_consume COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install_test -DSOURCE_DIR=${CMAKE_CURRENT_SOURCE_DIR}/install -DEXAMPLE_DEVICES=cpu -DEXAMPLE_DEVICE_COUNT=2 -P ${CMAKE_CURRENT_SOURCE_DIR}/install/run_install_test.cmake)
set_tests_properties(install_and_consume PROPERTIES TIMEOUT 600 ENVIRONMENT "POCL_DEVICES=pthread pthread")
# The tierflow command line, one ctest entry per case of tests/cli/run_cli_tests.sh.
foreach(cli_case render_png_exr unknown_scene_key unknown_option missing_scene malformed_set bad_extension devices help
                 empty_device_list host_memory failed_side_output output_over_input messages vtk_messages cost_limits
                 project_k project_k_bad_input mumford_shah mumford_shah_bad_input shadow_map pbvr_render tetrahedralize pbvr_mesh_convert multi_device
                 tune tune_bad_table budget_curve bench_quick bench_bad_suite bench_plot executor view_bad_input)
  add_test(NAME cli.${cli_case} COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli/run_cli_tests.sh $<TARGET_FILE:tierflow_cli> ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/cli_test ${cli_case})
  set_tests_properties(cli.${cli_case} PROPERTIES TIMEOUT 600)
endforeach()
tierflow_add_test(test_dispatcher test_dispatcher.cpp)
tierflow_add_test(test_dispatcher_emission test_dispatcher_emission.cpp)
tierflow_add_test(test_dispatcher_resident test_dispatcher_resident.cpp)
tierflow_add_test(test_dispatcher_errors test_dispatcher_errors.cpp)
tierflow_add_test(test_per_device test_per_device.cpp)
tierflow_add_test(test_load_balance test_load_balance.cpp)
tierflow_add_test(test_runtime test_runtime.cpp)
tierflow_add_test(test_raycast test_raycast.cpp)
tierflow_add_test(test_raycast_samples test_raycast_samples.cpp)
tierflow_add_test(test_empty_space test_empty_space.cpp)
tierflow_add_test(test_jitter test_jitter.cpp)
tierflow_add_test(test_gradient_cache test_gradient_cache.cpp)
tierflow_add_test(test_transfer_function test_transfer_function.cpp)
tierflow_add_test(test_camera test_camera.cpp)
tierflow_add_test(test_image_io test_image_io.cpp)
tierflow_add_test(test_device_image test_device_image.cpp)
tierflow_add_test(test_scene test_scene.cpp)
tierflow_add_test(test_scene_renderer test_scene_renderer.cpp)
tierflow_add_test(test_frame_budget test_frame_budget.cpp)
tierflow_add_test(test_budget_curves test_budget_curves.cpp)
# `tierflow view`'s server in-process, driven by httplib's client (tools/view/).
tierflow_add_test(test_view test_view.cpp)
target_link_libraries(test_view PRIVATE tierflow_view PkgConfig::CPP_HTTPLIB PkgConfig::TURBOJPEG)
# The page in headless chromium through the DevTools protocol (skipped, code 77, without chromium
# or python3-websocket); its screenshot lands in the build folder (docs/view.png is one of these).
add_test(NAME view.browser COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/view/browser_test.py $<TARGET_FILE:tierflow_cli>
         ${CMAKE_CURRENT_SOURCE_DIR}/view/view-test.json ${CMAKE_CURRENT_BINARY_DIR}/view_browser/view.png
         --data ${PROJECT_SOURCE_DIR}/data)
set_tests_properties(view.browser PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
# The same with a frame budget: interactive frames from the budget's levels, then refinement.
add_test(NAME view.browser_budget COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/view/browser_test.py $<TARGET_FILE:tierflow_cli>
         ${CMAKE_CURRENT_SOURCE_DIR}/view/view-test.json ${CMAKE_CURRENT_BINARY_DIR}/view_browser/view-budget.png
         --data ${PROJECT_SOURCE_DIR}/data --budget 30)
set_tests_properties(view.browser_budget PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77)
tierflow_add_test(test_parameters test_parameters.cpp)
tierflow_add_test(test_volume_io test_volume_io.cpp)
tierflow_add_test(test_dykstra test_dykstra.cpp)
tierflow_add_test(test_mumford_shah test_mumford_shah.cpp)
# The Mumford-Shah solver's image split over two PoCL devices (the case skips with one).
add_test(NAME mumford_shah.two_pocl_devices
         COMMAND test_mumford_shah "--test-case=mumford-shah: the image split over two devices*")
set_tests_properties(mumford_shah.two_pocl_devices PROPERTIES TIMEOUT 600
                     ENVIRONMENT "POCL_DEVICES=pthread pthread;TIERFLOW_DATA=${PROJECT_SOURCE_DIR}/data")
tierflow_add_test(test_npy test_npy.cpp)
tierflow_add_test(test_illumination test_illumination.cpp)
# The multi-device split of global illumination on two PoCL devices (the case skips with one).
add_test(NAME illumination.two_pocl_devices
         COMMAND test_illumination "--test-case=illumination: fragments split over two devices*")
set_tests_properties(illumination.two_pocl_devices PROPERTIES TIMEOUT 600
                     ENVIRONMENT "POCL_DEVICES=pthread pthread;TIERFLOW_DATA=${PROJECT_SOURCE_DIR}/data")
tierflow_add_test(test_tetra_mesh test_tetra_mesh.cpp)
tierflow_add_test(test_pbvr test_pbvr.cpp)
tierflow_add_test(test_tetra_raycast test_tetra_raycast.cpp)
# PBVR over two PoCL CPU devices: the split-and-merge case must equal one device.
add_test(NAME pbvr.two_pocl_devices COMMAND test_pbvr "--test-case=pbvr: cells split over two devices*")
set_tests_properties(pbvr.two_pocl_devices PROPERTIES TIMEOUT 600
                     ENVIRONMENT "POCL_DEVICES=pthread pthread;TIERFLOW_DATA=${PROJECT_SOURCE_DIR}/data")
# Emission on the device with more PoCL worker threads than cores: work-groups of one launch
# interleave as they would on a GPU, which two threads seldom show (cl/pbvr.cl, pbvr_flat_spans:
# PoCL 3.1 ran a group's barriers wrongly after a uniform `continue`). The global illuminator's
# group form has barriers behind uniform branches too.
add_test(NAME pbvr.eight_pocl_threads COMMAND test_pbvr
         "--test-case=flat prepared on the device*,counts and packages drawn on the device*,regrouping and depth-test*")
add_test(NAME illumination.eight_pocl_threads COMMAND test_illumination
         "--test-case=illumination: one work-item per package*,illumination: merged fragments and coarser*")
set_tests_properties(pbvr.eight_pocl_threads illumination.eight_pocl_threads PROPERTIES TIMEOUT 600
                     ENVIRONMENT "POCL_MAX_PTHREAD_COUNT=8;TIERFLOW_DATA=${PROJECT_SOURCE_DIR}/data")
tierflow_add_test(test_tuning test_tuning.cpp)
# plot_bench.py needs matplotlib; without it the case reports itself skipped.
set_tests_properties(cli.bench_plot PROPERTIES SKIP_RETURN_CODE 77)
# The README's one-way dependencies (dispatcher, host wings, tools), checked on every #include.
# The MPI rank layer (host/mpi/), under mpirun with 2 and 3 ranks (3 oversubscribes a 2-core
# machine): its own main, since MPI is initialised once per process around all cases. OpenMPI
# is kept local and quiet: shared memory and self only, no binding (each rank's PoCL spreads its
# threads over the cores), oversubscription allowed, root allowed (CI runs as root).
if(TIERFLOW_MPI)
  add_executable(test_mpi test_mpi.cpp support.cpp)
  target_link_libraries(test_mpi PRIVATE tierflow_mpi doctest::doctest)
  target_compile_definitions(test_mpi PRIVATE TIERFLOW_TEST_SOURCE_DATA_DIR="${PROJECT_SOURCE_DIR}/data")
  set(TIERFLOW_MPI_ENVIRONMENT
      "OMPI_MCA_btl=self,vader" "OMPI_MCA_btl_vader_single_copy_mechanism=none"
      "OMPI_MCA_rmaps_base_oversubscribe=1" "OMPI_MCA_hwloc_base_binding_policy=none"
      "OMPI_ALLOW_RUN_AS_ROOT=1" "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1" "TIERFLOW_DATA=${PROJECT_SOURCE_DIR}/data")
  foreach(ranks 2 3)
    add_test(NAME mpi.ranks_${ranks}
             COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} ${ranks} --oversubscribe $<TARGET_FILE:test_mpi>)
    set_tests_properties(mpi.ranks_${ranks} PROPERTIES TIMEOUT 300 ENVIRONMENT "${TIERFLOW_MPI_ENVIRONMENT}")
  endforeach()
  # Two PoCL devices per rank: Mumford-Shah's rank bands split again over each rank's devices.
  add_test(NAME mpi.ranks_2_two_devices
           COMMAND ${MPIEXEC_EXECUTABLE} ${MPIEXEC_NUMPROC_FLAG} 2 --oversubscribe $<TARGET_FILE:test_mpi>
                   "--test-case=mpi: Mumford-Shah's device method*")
  set_tests_properties(mpi.ranks_2_two_devices PROPERTIES TIMEOUT 300
                       ENVIRONMENT "${TIERFLOW_MPI_ENVIRONMENT};POCL_DEVICES=pthread pthread")
  # tierflow render under mpirun against one process (tests/mpi/run_mpi_cli_tests.sh); the
  # missing piece's timeout is what a hang would run into.
  foreach(mpi_case pbvr_2 pbvr_3 raycast_2 raycast_3 global_2 global_3 pvtu_3 mumford_shah_3 mumford_shah_device_2 bench_2 missing_piece)
    add_test(NAME mpi.cli.${mpi_case}
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mpi/run_mpi_cli_tests.sh $<TARGET_FILE:tierflow_cli>
                     ${MPIEXEC_EXECUTABLE} ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/mpi_cli_test ${mpi_case})
    set_tests_properties(mpi.cli.${mpi_case} PROPERTIES TIMEOUT 120 SKIP_RETURN_CODE 77
                         ENVIRONMENT "${TIERFLOW_MPI_ENVIRONMENT}")
  endforeach()
endif()

add_test(NAME layering COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layering.cmake)
