# The aloftd replicas. Sessions live in a replica's memory: the proxy
# (proxy.yaml) routes every call of a session to one replica by a
# consistent hash of its x-aloft-route header, so the replicas need stable
# names (a StatefulSet) but no shared state. A replica that goes away
# takes its sessions with it; their calls move to another replica, which
# answers NOT_FOUND until the client creates them again (docs/deploy.md).
apiVersion: v1
kind: Service
metadata:
  name: aloftd
  labels: {app: aloftd}
spec:
  clusterIP: None  # headless: a DNS name per pod (aloftd-0.aloftd, ...)
  # The proxy resolves every replica's name when it starts, ready or not.
  publishNotReadyAddresses: true
  selector: {app: aloftd}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
    - {name: metrics, port: 9464, targetPort: metrics}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: aloftd
  labels: {app: aloftd}
spec:
  serviceName: aloftd
  replicas: 3
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: aloftd}
  template:
    metadata:
      labels: {app: aloftd}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9464"
    spec:
      # SIGTERM drains: health NOT_SERVING (readiness fails, the pod leaves
      # the endpoints), shutdown_grace_s = 10 s for calls in flight, then
      # exit; 15 s leaves the drain its time before SIGKILL.
      terminationGracePeriodSeconds: 15
      containers:
        - name: aloftd
          image: aloft:latest
          imagePullPolicy: IfNotPresent
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9464}
          # The gRPC health protocol: the service by name for readiness
          # (NOT_SERVING while draining), the server as a whole for liveness.
          readinessProbe:
            grpc: {port: 50051, service: aloft.v1.Planner}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            initialDelaySeconds: 5
            periodSeconds: 10
            failureThreshold: 3
          # aloftd's latency figures are for 2 cores (docs/benchmarks.md).
          resources:
            requests: {cpu: "2", memory: 1Gi}
            limits: {cpu: "2", memory: 4Gi}
          volumeMounts:
            - {name: config, mountPath: /etc/aloft}
            - {name: state, mountPath: /var/lib/aloft}
      volumes:
        - name: config
          configMap: {name: aloftd-config}
  # One volume per replica: its SQLite session store, kept across restarts
  # and rescheduling (a replica comes back with its sessions).
  volumeClaimTemplates:
    - metadata: {name: state}
      spec:
        accessModes: [ReadWriteOnce]
        resources: {requests: {storage: 10Gi}}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: aloftd
spec:
  maxUnavailable: 1  # a voluntary eviction moves one replica's sessions at a time
  selector:
    matchLabels: {app: aloftd}
