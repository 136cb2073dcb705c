aloft_library(search
  SOURCES fast_marching.cc safe_region_rrt.cc
  DEPS aloft::map aloft::common)
