# aloftd configuration for the container: listens on every interface.
# Every key and its range: aloftd --help.
listen_address: 0.0.0.0:50051
# Plaintext beyond loopback: the container's network is private and the
# proxy in front (deploy/proxy) is what clients reach. To serve TLS from
# aloftd itself, mount a certificate and key and set tls.cert_file and
# tls.key_file instead (docs/security.md).
plaintext: any
worker_threads: 2
queue_capacity: 256
max_receive_message_bytes: 67108864
shutdown_grace_s: 10
log_level: info
# Sessions survive restarts in this SQLite file (the image's volume).
store:
  sqlite_path: /var/lib/aloft/sessions.db
# Prometheus /metrics on a listener of its own.
metrics_address: 0.0.0.0:9464
sessions:
  max_sessions: 256
  idle_ttl_s: 600
  max_points: 10000000
  max_queued_requests: 16
