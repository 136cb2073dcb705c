aloft_library(map
  SOURCES raw_points.cc forest.cc kd_tree.cc
  DEPS aloft::common)
