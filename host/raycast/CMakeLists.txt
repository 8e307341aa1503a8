# Volume ray casting with local (Blinn-Phong) shading, and its double-precision reference.
target_sources(tierflow_lib PRIVATE
  raycast_parameters.cpp
  raycast_reference.cpp
  empty_space.cpp
  gradient_cache.cpp
  volume_samples.cpp
  raycast_setup.cpp
  raycaster.cpp
  scene_arguments.cpp)
