aloft_library(common
  SOURCES stop_condition.cc status.cc
  DEPS Eigen3::Eigen absl::status absl::statusor absl::strings absl::str_format)
