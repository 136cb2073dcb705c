# What the service adds to a plan: PlanTrajectory(MIN_SNAP_WAYPOINTS) on
# forest sessions at a low rate, where nothing queues; aloft-load reports
# each call's latency less the server's own stage timings ("overhead").
name: overhead
load:
  mode: open
  rate_per_s: 20
  warmup_s: 2
  duration_s: 20
  deadline_s: 1
sessions:
  count: 2
  pillars: 100
  layers: raw,esdf
mix:
  min_snap: 1
