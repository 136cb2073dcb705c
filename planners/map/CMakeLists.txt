# OctoMap is linked privately: its headers appear only in occupancy.cc.
find_package(octomap REQUIRED)
aloft_library(map
  SOURCES raw_points.cc forest.cc kd_tree.cc esdf.cc point_map.cc occupancy.cc
  DEPS aloft::common
  PRIVATE_DEPS ${OCTOMAP_LIBRARIES})
