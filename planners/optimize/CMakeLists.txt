aloft_library(optimize
  SOURCES min_snap.cc time_heuristic.cc time_optimal.cc
  DEPS aloft::trajectory aloft::solver)
