# aloftd configuration for the container: listens on every interface.
# Every key and its range: aloftd --help.
listen_address: 0.0.0.0:50051
worker_threads: 2
queue_capacity: 256
max_receive_message_bytes: 67108864
shutdown_grace_s: 10
log_level: info
# Prometheus /metrics on a listener of its own.
metrics_address: 0.0.0.0:9464
sessions:
  max_sessions: 256
  idle_ttl_s: 600
  max_points: 10000000
  max_queued_requests: 16
