aloft_library(search
  SOURCES fast_marching.cc
  DEPS aloft::map aloft::common)
