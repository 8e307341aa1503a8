# Global illumination: the image-plane-sweep deep shadow map, and its double-precision reference.
target_sources(tierflow_lib PRIVATE
  illumination.cpp
  illumination_parameters.cpp
  illumination_reference.cpp
  illumination_setup.cpp)
