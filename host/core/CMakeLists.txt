# Shared data types of every wing: volumes, meshes, transfer functions, cameras, images, errors, parallel loops.
target_sources(tierflow_lib PRIVATE
  camera.cpp
  device_image.cpp
  host_memory.cpp
  image.cpp
  parameters.cpp
  procedural_volume.cpp
  tetra_mesh.cpp
  transfer_function.cpp
  volume.cpp
  volume_tetrahedralize.cpp)
