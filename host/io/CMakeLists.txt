# File formats: volumes, meshes, images, .npy, channel PNGs.
target_sources(tierflow_lib PRIVATE
  channel_png.cpp
  image_io.cpp
  npy.cpp
  volume_io.cpp)
