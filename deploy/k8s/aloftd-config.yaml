# aloftd's configuration in the pods (as deploy/aloftd.yaml).
listen_address: 0.0.0.0:50051
# The pod network is private; clients reach the proxy (docs/security.md).
plaintext: any
metrics_address: 0.0.0.0:9464
# Each replica's sessions survive a restart on its own volume.
store:
  sqlite_path: /var/lib/aloft/sessions.db
worker_threads: 2
queue_capacity: 256
shutdown_grace_s: 10
log_level: info
sessions:
  max_sessions: 256
  idle_ttl_s: 600
  max_queued_requests: 16
