# Scene files on top of every wing: parsing, the per-device tuning table.
target_sources(tierflow_lib PRIVATE
  device_tuning.cpp
  scene.cpp)
