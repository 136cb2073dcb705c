# The session-affinity proxy: nginx routing each call to an aloftd replica
# by a consistent hash of its x-aloft-route header. Its nginx.conf carries
# deploy/proxy/route.conf and grpc.conf verbatim (tests/deploy checks it).
apiVersion: v1
kind: ConfigMap
metadata:
  name: aloft-proxy
data:
  nginx.conf: |
    worker_processes 1;
    events {}
    http {
      access_log off;
      upstream aloftd {
        # Session affinity (inside an nginx `upstream` block of aloftd replicas).
        # Sessions live in one replica's memory, so every call of a session must
        # reach the replica that holds it: clients send a routing key in the
        # x-aloft-route header on every call, CreateSession included (the C++
        # client sends the session's vehicle name), and the replica is picked by a
        # consistent (ketama) hash of it. A replica that stops moves only its own
        # keys: its sessions answer NOT_FOUND from their new replica, and clients
        # create them again there.
        hash $http_x_aloft_route consistent;
        server aloftd-0.aloftd:50051 max_fails=1 fail_timeout=5s;
        server aloftd-1.aloftd:50051 max_fails=1 fail_timeout=5s;
        server aloftd-2.aloftd:50051 max_fails=1 fail_timeout=5s;
      }
      server {
        listen 50051 http2;
        location / {
          # The gRPC route to the aloftd upstream (inside an nginx `location`).
          grpc_pass grpc://aloftd;
          # Navigate streams last a flight; uploads carry up to aloftd's
          # max_receive_message_bytes (64 MiB) per message.
          grpc_read_timeout 1h;
          grpc_send_timeout 1h;
          client_max_body_size 64m;
          # A replica that cannot be reached is skipped for the next on the ring
          # (nothing was sent to it, so the call is not repeated).
          grpc_next_upstream error timeout;
        }
      }
    }
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: aloft-proxy
  labels: {app: aloft-proxy}
spec:
  replicas: 2
  selector:
    matchLabels: {app: aloft-proxy}
  template:
    metadata:
      labels: {app: aloft-proxy}
    spec:
      containers:
        - name: nginx
          image: nginx:1.22
          ports:
            - {name: grpc, containerPort: 50051}
          readinessProbe:
            tcpSocket: {port: grpc}
            periodSeconds: 5
          resources:
            requests: {cpu: 250m, memory: 64Mi}
            limits: {cpu: "1", memory: 256Mi}
          volumeMounts:
            - {name: config, mountPath: /etc/nginx/nginx.conf, subPath: nginx.conf}
      volumes:
        - name: config
          configMap: {name: aloft-proxy}
---
apiVersion: v1
kind: Service
metadata:
  name: aloft
spec:
  selector: {app: aloft-proxy}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
