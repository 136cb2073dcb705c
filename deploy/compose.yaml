# Three aloftd replicas behind nginx, routed by session (x-aloft-route,
# deploy/proxy/route.conf), and Prometheus scraping each replica's /metrics.
#   docker compose -f deploy/compose.yaml up --build
# Clients connect to localhost:50051 (the proxy); Prometheus on :9090.
name: aloft
x-aloftd: &aloftd
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  image: aloft:latest
  restart: unless-stopped
  # SIGTERM drains: shutdown_grace_s (10 s) for in-flight calls, then exit.
  stop_grace_period: 15s
  cpus: 2
services:
  # Each replica keeps its sessions in a volume of its own.
  aloftd-0: {<<: *aloftd, volumes: ["aloftd-0:/var/lib/aloft"]}
  aloftd-1: {<<: *aloftd, volumes: ["aloftd-1:/var/lib/aloft"]}
  aloftd-2: {<<: *aloftd, volumes: ["aloftd-2:/var/lib/aloft"]}
  proxy:
    image: nginx:1.22
    depends_on: [aloftd-0, aloftd-1, aloftd-2]
    ports: ["50051:50051"]
    volumes:
      - ./proxy/nginx.conf:/etc/nginx/nginx.conf:ro
      - ./proxy/route.conf:/etc/nginx/aloft/route.conf:ro
      - ./proxy/grpc.conf:/etc/nginx/aloft/grpc.conf:ro
  prometheus:
    image: prom/prometheus:v2.45.0
    depends_on: [aloftd-0, aloftd-1, aloftd-2]
    ports: ["9090:9090"]
    volumes:
      - ./prometheus.yml:/etc/prometheus/prometheus.yml:ro
volumes:
  aloftd-0:
  aloftd-1:
  aloftd-2:
