# Sessions that come and go: create, upload a 100-pillar forest (raw points
# and ESDF), plan minimum snap through it, delete. For soaks: memory must
# come back.
name: session-churn
load:
  mode: open
  rate_per_s: 5
  warmup_s: 10
  duration_s: 60
  deadline_s: 5
sessions:
  count: 1
  pillars: 100
  layers: raw,esdf
mix:
  session_churn: 1
