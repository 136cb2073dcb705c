# Prometheus for deploy/compose.yaml: every replica's metrics listener
# (deploy/aloftd.yaml: metrics_address 0.0.0.0:9464).
global:
  scrape_interval: 5s
scrape_configs:
  - job_name: aloftd
    static_configs:
      - targets: ["aloftd-0:9464", "aloftd-1:9464", "aloftd-2:9464"]
