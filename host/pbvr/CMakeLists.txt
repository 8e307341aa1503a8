# Particle-based volume rendering of tetrahedral meshes, and its references.
target_sources(tierflow_lib PRIVATE
  pbvr.cpp
  pbvr_count_scan.cpp
  pbvr_parameters.cpp
  pbvr_reference.cpp
  tetra_raycast_reference.cpp)
