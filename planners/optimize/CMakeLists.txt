aloft_library(optimize
  SOURCES min_snap.cc time_heuristic.cc time_grid.cc time_optimal.cc time_reachability.cc bezier_corridor.cc space_time.cc obstacle_distance.cc gradient_trajectory.cc
    bspline_replan.cc
  DEPS aloft::trajectory aloft::solver aloft::map)
