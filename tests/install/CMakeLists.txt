# A consumer of the installed tierflow package, as another project would write it.
# Built and run by run_install_test.cmake (ctest: install_and_consume).
cmake_minimum_required(VERSION 3.25)
project(tierflow_install_example LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(tierflow REQUIRED)

add_executable(example example.cpp)
target_compile_options(example PRIVATE -Wall -Wextra)
target_link_libraries(example tierflow::tierflow)
