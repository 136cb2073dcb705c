find_path(QHULL_INCLUDE_DIR libqhull_r/qhull_ra.h REQUIRED)
find_library(QHULL_R_LIBRARY qhull_r REQUIRED)

aloft_library(corridor
  SOURCES cubes.cc convex_cluster.cc taught_corridor.cc
  DEPS aloft::search aloft::map aloft::common
  PRIVATE_DEPS ${QHULL_R_LIBRARY})
target_include_directories(aloft_corridor SYSTEM PRIVATE ${QHULL_INCLUDE_DIR})
