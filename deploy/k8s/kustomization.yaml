# aloftd on Kubernetes: a StatefulSet of replicas (stable names for the
# proxy's upstreams), a headless Service, a PodDisruptionBudget, and the
# session-affinity proxy (nginx, deploy/proxy/route.conf) in front.
#   kubectl apply -k deploy/k8s
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - aloftd.yaml
  - proxy.yaml
configMapGenerator:
  - name: aloftd-config
    files:
      - aloftd.yaml=aloftd-config.yaml
