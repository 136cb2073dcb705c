aloft_library(solver
  SOURCES sparse_ldl.cc cones.cc conic_solver.cc problem_builder.cc
  DEPS aloft::common Eigen3::Eigen)
