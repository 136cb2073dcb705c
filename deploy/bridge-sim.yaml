# aloft-bridge flying aloft-sim's short forest (aloft-sim --world short):
# the session covers the world, the goal is the scenario's. Every key and
# its range: aloft-bridge --help.
server_address: 127.0.0.1:50051
planner: gradient
goal_m: 17,5,1.5
session:
  vehicle: aloft-sim
  bounds_min_m: 0,0,0
  bounds_max_m: 20,10,4
  resolution_m: 0.1
  robot_radius_m: 0.3
  max_speed_mps: 2
  max_acceleration_mps2: 2
filter:
  max_range_m: 5
autopilot:
  bind: 127.0.0.1:14540
  address: 127.0.0.1:14580
sensors:
  bind: 127.0.0.1:14600
lockstep: true
log_level: info
