# The planning RPCs on sessions that each hold a seeded forest (raw points
# and ESDF at 0.2 m, 40 x 20 x 5 m, 100 pillars kept 3.5 m off the route, so that minimum snap through its waypoints verifies).
name: plan-mix
load:
  mode: open
  arrivals: poisson
  rate_per_s: 20
  warmup_s: 2
  duration_s: 10
  deadline_s: 2
sessions:
  count: 8
  pillars: 100
  layers: raw,esdf
mix:
  min_snap: 0.4
  fmm_bezier: 0.2
  point_cloud_rrt: 0.2
  optimize_time: 0.2
sweep:
  start_per_s: 4
  factor: 1.3
  step_s: 8
  steps: 16
