# MPI ranks as tier one's outer level (README "Running under MPI"): the rank layer and the scenes
# rendered over ranks. Built only with TIERFLOW_MPI=ON; the command line links it there.
add_library(tierflow_mpi STATIC mpi_ranks.cpp mpi_render.cpp mpi_mumford_shah.cpp)
target_link_libraries(tierflow_mpi PUBLIC tierflow_lib MPI::MPI_CXX)
target_compile_definitions(tierflow_mpi PUBLIC TIERFLOW_HAVE_MPI=1)
