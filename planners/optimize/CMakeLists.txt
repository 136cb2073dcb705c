aloft_library(optimize
  SOURCES min_snap.cc time_heuristic.cc
  DEPS aloft::trajectory)
