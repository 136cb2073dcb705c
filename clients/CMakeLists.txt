# Clients depend on the generated API and the trajectory evaluator only.
aloft_library(client
  SOURCES cpp/client.cc cpp/cloud_io.cc
  DEPS aloft::proto aloft::convert aloft::trajectory gRPC::grpc++
  PRIVATE_DEPS aloft_pcl)

add_executable(aloft cli/main.cc cli/mission.cc cli/args.cc)
target_link_libraries(aloft PRIVATE aloft::client aloft::map)
aloft_warnings(aloft)

# The onboard bridge's pieces (aloft-bridge). PCL stays inside sensors.cc.
aloft_library(bridge SOURCES bridge/mavlink.cc bridge/sensors.cc bridge/trajectory_server.cc bridge/bridge.cc
  bridge/udp.cc bridge/sensor_stream.cc bridge/autopilot.cc bridge/node.cc
  DEPS Eigen3::Eigen absl::status absl::statusor aloft::trajectory aloft::client spdlog::spdlog
  PRIVATE_DEPS aloft_pcl)

# The quadrotor simulator's pieces (aloft-sim).
aloft_library(sim SOURCES sim/quadrotor.cc sim/se3_controller.cc sim/vehicle.cc sim/world.cc sim/sensors.cc
  sim/flight.cc sim/node.cc
  DEPS Eigen3::Eigen absl::status aloft::common aloft::map aloft::bridge)
