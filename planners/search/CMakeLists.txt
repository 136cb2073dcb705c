aloft_library(search
  SOURCES fast_marching.cc line_of_sight.cc safe_region_rrt.cc
  DEPS aloft::map aloft::common)
