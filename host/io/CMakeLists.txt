# File formats: volumes, meshes, images, .npy, channel PNGs.
target_sources(tierflow_lib PRIVATE
  atomic_file.cpp
  channel_png.cpp
  mesh_io.cpp
  image_file_support.cpp
  image_io.cpp
  mesh_header_check.cpp
  npy.cpp
  volume_den.cpp
  volume_format_support.cpp
  volume_io.cpp
  volume_legacy_vtk.cpp
  volume_metaimage.cpp
  volume_nifti.cpp
  volume_nrrd.cpp
  volume_vti.cpp
  vtk_messages.cpp
  vtk_xml_check.cpp)
