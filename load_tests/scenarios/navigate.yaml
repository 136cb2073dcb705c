# Vehicles flying on Navigate streams: each sends its odometry and a scan
# (at most 1000 forest points within 6 m) at 10 Hz and follows what comes
# back exactly; its session starts with an empty map (ESDF at 0.2 m).
name: navigate
load:
  mode: streams
  warmup_s: 3
  duration_s: 20
  deadline_s: 2
sessions:
  pillars: 100
  layers: raw,esdf
navigate:
  vehicles: 20
  rate_hz: 10
  scan_range_m: 6
  scan_points: 1000
