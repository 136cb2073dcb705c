#!/usr/bin/env python3
"""The deployment manifests say what docs/deploy.md promises.

deploy/k8s renders (kubectl kustomize, offline) to a StatefulSet of aloftd
behind a headless Service, with gRPC health probes, 2 CPUs, a termination
grace that covers aloftd's drain, a PodDisruptionBudget, and the nginx
proxy whose configuration carries deploy/proxy/route.conf and grpc.conf
verbatim, one upstream per replica; deploy/compose.yaml runs the same
proxy files in front of its replicas, and Prometheus scrapes each. When a
cluster answers, `kubectl apply --dry-run=client` validates the manifests
against it too (it needs an API server for the kinds' schemas).
  tests/deploy/manifests_test.py SOURCE_DIR
"""
import os
import re
import shutil
import subprocess
import sys

import yaml

failures = []


def check(condition, what):
    print(("ok   " if condition else "FAIL ") + what)
    if not condition:
        failures.append(what)


def directives(path):
    """The non-comment, non-empty lines of an nginx snippet, stripped."""
    with open(path) as f:
        return [l.strip() for l in f if l.strip() and not l.strip().startswith("#")]


def main(source):
    deploy = os.path.join(source, "deploy")
    route = directives(os.path.join(deploy, "proxy/route.conf"))
    grpc = directives(os.path.join(deploy, "proxy/grpc.conf"))
    check(route == ["hash $http_x_aloft_route consistent;"], "route.conf hashes x-aloft-route consistently")
    check("grpc_pass grpc://aloftd;" in grpc, "grpc.conf passes gRPC to the aloftd upstream")

    # ---------------------------------------------------------------- k8s
    kubectl = shutil.which("kubectl")
    if not kubectl:
        print("skip deploy/k8s: kubectl is not installed (it renders the kustomization)")
    else:
        rendered = subprocess.run([kubectl, "kustomize", os.path.join(deploy, "k8s")], check=True,
                                  capture_output=True, text=True).stdout
        docs = [d for d in yaml.safe_load_all(rendered) if d]
        by_kind = {}
        for d in docs:
            by_kind.setdefault(d["kind"], []).append(d)
        sts = by_kind.get("StatefulSet", [None])[0]
        check(sts is not None, "a StatefulSet of aloftd")
        services = {s["metadata"]["name"]: s for s in by_kind.get("Service", [])}
        headless = services.get(sts["spec"]["serviceName"]) if sts else None
        check(headless is not None and headless["spec"].get("clusterIP") == "None",
              "its serviceName is a headless Service")
        pod = sts["spec"]["template"]["spec"]
        c = pod["containers"][0]
        ports = {p["name"]: p["containerPort"] for p in c["ports"]}
        check(ports.get("grpc") == 50051 and ports.get("metrics") == 9464, "gRPC on 50051, metrics on 9464")
        check(c.get("readinessProbe", {}).get("grpc", {}).get("port") == 50051
              and c["readinessProbe"]["grpc"].get("service") == "aloft.v1.Planner",
              "readiness through the gRPC health protocol, aloft.v1.Planner by name (NOT_SERVING while draining)")
        check(c.get("livenessProbe", {}).get("grpc", {}).get("port") == 50051, "liveness through gRPC health")
        res = c.get("resources", {})
        check(str(res.get("requests", {}).get("cpu")) == "2" and str(res.get("limits", {}).get("cpu")) == "2",
              "requests and limits of 2 CPUs")
        config_maps = {m["metadata"]["name"]: m for m in by_kind.get("ConfigMap", [])}
        volume = next(v for v in pod["volumes"] if v["name"] == "config")
        aloftd_config = yaml.safe_load(config_maps[volume["configMap"]["name"]]["data"]["aloftd.yaml"])
        mount = next(m for m in c["volumeMounts"] if m["name"] == "config")
        check(mount["mountPath"] == "/etc/aloft", "the config map replaces /etc/aloft/aloftd.yaml (the image's --config)")
        grace = pod.get("terminationGracePeriodSeconds", 30)
        check(grace >= aloftd_config["shutdown_grace_s"] + 2,
              f"termination grace {grace} s covers shutdown_grace_s {aloftd_config['shutdown_grace_s']} s")
        check(aloftd_config.get("metrics_address") == "0.0.0.0:9464", "pods serve metrics on 9464")
        store_dir = os.path.dirname(aloftd_config.get("store", {}).get("sqlite_path", ""))
        claims = [t["metadata"]["name"] for t in sts["spec"].get("volumeClaimTemplates", [])]
        check(any(m["mountPath"] == store_dir and m["name"] in claims for m in c["volumeMounts"]),
              f"each replica's session store ({store_dir}) is on a volume claim of its own")
        pdb = by_kind.get("PodDisruptionBudget", [None])[0]
        check(pdb is not None and pdb["spec"]["selector"]["matchLabels"] == sts["spec"]["selector"]["matchLabels"],
              "a PodDisruptionBudget over the replicas")
        check(pdb is not None and pdb["spec"].get("maxUnavailable") == 1, "one replica at a time")
        nginx = config_maps["aloft-proxy"]["data"]["nginx.conf"]
        lines = [l.strip() for l in nginx.splitlines()]
        check(all(d in lines for d in route + grpc), "the proxy's nginx.conf carries route.conf and grpc.conf")
        upstreams = re.findall(r"server (\S+):50051", nginx)
        expected = [f"{sts['metadata']['name']}-{i}.{headless['metadata']['name']}" for i in range(sts["spec"]["replicas"])]
        check(upstreams == expected, f"one upstream per replica, by its stable name: {upstreams}")
        cluster = subprocess.run([kubectl, "cluster-info"], capture_output=True, text=True, timeout=30)
        if cluster.returncode == 0:
            dry = subprocess.run([kubectl, "apply", "--dry-run=client", "-k", os.path.join(deploy, "k8s")],
                                 capture_output=True, text=True)
            check(dry.returncode == 0, "kubectl apply --dry-run=client accepts the manifests: " + dry.stderr.strip())
        else:
            print("skip kubectl apply --dry-run=client: no cluster answers (it needs an API server's schemas)")

    # ---------------------------------------------------------------- compose
    with open(os.path.join(deploy, "compose.yaml")) as f:
        compose = yaml.safe_load(f)
    services = compose["services"]
    replicas = sorted(n for n in services if n.startswith("aloftd-"))
    check(len(replicas) == 3, f"three aloftd replicas: {replicas}")
    check(all(services[n]["build"]["dockerfile"] == "deploy/Dockerfile" for n in replicas), "built from deploy/Dockerfile")
    proxy = services["proxy"]
    mounted = {v.split(":")[0]: v.split(":")[1] for v in proxy["volumes"]}
    for local in mounted:
        check(os.path.exists(os.path.join(deploy, local)), f"the proxy mounts {local}, which exists")
    conf = open(os.path.join(deploy, "proxy/nginx.conf")).read()
    includes = re.findall(r"include (\S+);", conf)
    check(sorted(includes) == sorted(m for m in mounted.values() if m != "/etc/nginx/nginx.conf"),
          "nginx.conf includes what compose mounts")
    check(re.findall(r"server (\S+):50051", conf) == replicas, "the compose proxy's upstreams are the replicas")
    with open(os.path.join(deploy, "prometheus.yml")) as f:
        prom = yaml.safe_load(f)
    targets = [t for sc in prom["scrape_configs"] for g in sc["static_configs"] for t in g["targets"]]
    check(targets == [f"{n}:9464" for n in replicas], "Prometheus scrapes every replica's metrics")
    with open(os.path.join(deploy, "aloftd.yaml")) as f:
        image_store = os.path.dirname(yaml.safe_load(f)["store"]["sqlite_path"])
    state = [v.split(":") for n in replicas for v in services[n].get("volumes", [])]
    check(sorted(s[1] for s in state) == [image_store] * len(replicas)
          and len({s[0] for s in state}) == len(replicas) and all(s[0] in compose.get("volumes", {}) for s in state),
          f"each compose replica keeps its session store ({image_store}) in a named volume of its own")
    grace = int(services[replicas[0]]["stop_grace_period"].rstrip("s"))
    check(grace >= yaml.safe_load(open(os.path.join(deploy, "aloftd.yaml")))["shutdown_grace_s"] + 2,
          "compose's stop grace covers aloftd's drain")

    print(f"{'FAILED' if failures else 'passed'}: {len(failures)} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
