aloft_library(map
  SOURCES raw_points.cc forest.cc
  DEPS aloft::common)
