aloft_library(map
  SOURCES raw_points.cc forest.cc kd_tree.cc esdf.cc point_map.cc
  DEPS aloft::common)
