# Consumers of the installed tierflow package, as another project would write them.
# Built and run by run_install_test.cmake (ctest: install_and_consume).
#   example       links tierflow::dispatcher alone (find_package(tierflow COMPONENTS dispatcher)):
#                 needs OpenCL only, and is configured with glm made unfindable to prove it
#   full_library  with -DTIERFLOW_EXAMPLE_FULL=ON, links tierflow::tierflow (needs glm too)
cmake_minimum_required(VERSION 3.25)
project(tierflow_install_example LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
option(TIERFLOW_EXAMPLE_FULL "Also build a program that links the full library" OFF)

find_package(tierflow REQUIRED COMPONENTS dispatcher)
add_executable(example example.cpp)
target_compile_options(example PRIVATE -Wall -Wextra)
target_link_libraries(example tierflow::dispatcher)

if(TIERFLOW_EXAMPLE_FULL)
  find_package(tierflow REQUIRED COMPONENTS tierflow)
  add_executable(full_library full_library.cpp)
  target_compile_options(full_library PRIVATE -Wall -Wextra)
  target_link_libraries(full_library tierflow::tierflow)
endif()
