aloft_library(trajectory
  SOURCES polynomial.cc bezier.cc bernstein.cc verify.cc
  DEPS aloft::common)
