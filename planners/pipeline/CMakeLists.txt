aloft_library(pipeline
  SOURCES min_snap_planner.cc fmm_bezier_planner.cc
  DEPS aloft::optimize aloft::corridor aloft::search aloft::trajectory aloft::common)
