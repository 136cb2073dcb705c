aloft_library(pipeline
  SOURCES min_snap_planner.cc
  DEPS aloft::optimize aloft::trajectory aloft::common)
