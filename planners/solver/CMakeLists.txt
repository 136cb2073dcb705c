aloft_library(solver
  SOURCES sparse_ldl.cc cones.cc conic_solver.cc problem_builder.cc nlopt_minimizer.cc least_squares.cc newton_trust_region.cc
  DEPS aloft::common Eigen3::Eigen
  PRIVATE_DEPS NLopt::nlopt Ceres::ceres)
