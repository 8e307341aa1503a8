# Dykstra's projection onto the Mumford-Shah set K.
target_sources(tierflow_lib PRIVATE
  dykstra.cpp
  dykstra_sparse.cpp)
