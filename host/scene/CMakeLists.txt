# Scene files on top of every wing: parsing, the per-device tuning table, the renderer chooser.
target_sources(tierflow_lib PRIVATE
  device_tuning.cpp
  renderer_choice.cpp
  scene.cpp
  scene_cost.cpp
  scene_renderer.cpp
  frame_budget.cpp
  budget_curves.cpp)
