aloft_library(corridor
  SOURCES cubes.cc
  DEPS aloft::search aloft::map aloft::common)
