aloft_library(optimize
  SOURCES min_snap.cc time_heuristic.cc time_optimal.cc bezier_corridor.cc
  DEPS aloft::trajectory aloft::solver)
