aloft_library(pipeline
  SOURCES min_snap_planner.cc corridor_trajectory.cc fmm_bezier_planner.cc point_cloud_rrt_planner.cc gradient_planner.cc receding_horizon.cc
    repeat_planner.cc repeat_replanner.cc
  DEPS aloft::optimize aloft::corridor aloft::search aloft::trajectory aloft::common)
