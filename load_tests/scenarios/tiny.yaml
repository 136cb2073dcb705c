# The service's own overhead: GetSession of an existing session, which
# touches no map and plans nothing.
name: tiny
load:
  mode: open
  rate_per_s: 200
  warmup_s: 2
  duration_s: 10
  deadline_s: 1
sessions:
  count: 4
  pillars: 0
  layers: raw
mix:
  get_session: 1
