# Clients depend on the generated API and the trajectory evaluator only.
aloft_library(client
  SOURCES cpp/client.cc cpp/cloud_io.cc
  DEPS aloft::proto aloft::convert aloft::trajectory gRPC::grpc++
  PRIVATE_DEPS aloft_pcl)

add_executable(aloft cli/main.cc cli/mission.cc cli/args.cc cli/fly.cc)
target_link_libraries(aloft PRIVATE aloft::client aloft::map aloft::sim)
aloft_warnings(aloft)

# The onboard bridge's pieces (aloft-bridge). PCL stays inside sensors.cc.
aloft_library(bridge SOURCES bridge/mavlink.cc bridge/sensors.cc bridge/trajectory_server.cc bridge/bridge.cc
  bridge/udp.cc bridge/sensor_stream.cc bridge/autopilot.cc bridge/node.cc bridge/config.cc
  DEPS Eigen3::Eigen absl::status absl::statusor aloft::trajectory aloft::client aloft::config spdlog::spdlog
  PRIVATE_DEPS aloft_pcl)

# The quadrotor simulator's pieces (aloft-sim).
aloft_library(sim SOURCES sim/quadrotor.cc sim/se3_controller.cc sim/vehicle.cc sim/world.cc sim/sensors.cc
  sim/flight.cc sim/node.cc sim/teach.cc
  DEPS Eigen3::Eigen absl::status aloft::common aloft::map aloft::corridor aloft::bridge aloft::client)

add_executable(aloft-bridge bridge/main.cc)
target_link_libraries(aloft-bridge PRIVATE aloft::bridge)
aloft_warnings(aloft-bridge)

add_executable(aloft-sim sim/main.cc)
target_link_libraries(aloft-sim PRIVATE aloft::sim aloft::config)
aloft_warnings(aloft-sim)
