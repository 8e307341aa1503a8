# The Mumford-Shah image solver built on the Dykstra projection.
target_sources(tierflow_lib PRIVATE
  mumford_shah.cpp
  mumford_shah_grid.cpp
  mumford_shah_lagrange.cpp)
