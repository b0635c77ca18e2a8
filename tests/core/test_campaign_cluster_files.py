"""The cluster configurations under cluster/ are valid for the Ray they ship with."""

from pathlib import Path

import ray
import yaml

CLUSTER = Path(__file__).resolve().parents[2] / "cluster"


def test_the_launcher_config_passes_rays_own_schema():
    from ray.autoscaler._private.util import prepare_config, validate_config

    config = yaml.safe_load((CLUSTER / "ray-cluster.yaml").read_text())
    validate_config(prepare_config(config))  # raises on an invalid config
    assert config["provider"]["type"] == "local"
    assert any("pip install -e" in c for c in config["setup_commands"])
    assert all("--include-dashboard=false" in c for c in config["head_start_ray_commands"] if "start" in c)


def test_the_kuberay_manifest_matches_the_installed_ray():
    manifest = yaml.safe_load((CLUSTER / "kuberay-raycluster.yaml").read_text())
    assert manifest["apiVersion"] == "ray.io/v1" and manifest["kind"] == "RayCluster"
    spec = manifest["spec"]
    assert spec["rayVersion"] == ray.__version__
    head = spec["headGroupSpec"]["template"]["spec"]["containers"][0]
    workers = [g["template"]["spec"]["containers"][0] for g in spec["workerGroupSpecs"]]
    assert all(w["image"] == head["image"] for w in workers)
    assert all({"name": "OMP_NUM_THREADS", "value": "1"} in c["env"] for c in [head, *workers])
    assert f"rayproject/ray:{ray.__version__}-py311" in (CLUSTER / "Dockerfile").read_text()


def test_the_kuberay_worker_group_really_autoscales():
    spec = yaml.safe_load((CLUSTER / "kuberay-raycluster.yaml").read_text())["spec"]
    assert spec["enableInTreeAutoscaling"] is True  # without it KubeRay never changes the replica count
    (sim,) = spec["workerGroupSpecs"]
    assert 1 <= sim["minReplicas"] <= sim["replicas"] <= sim["maxReplicas"]
    assert sim["maxReplicas"] > sim["minReplicas"]
    assert spec["headGroupSpec"]["rayStartParams"]["num-cpus"] == "0"  # trials (and so scaling) on the workers
    readme = (CLUSTER / "README.md").read_text()
    assert "enableInTreeAutoscaling" in readme and "request_resources" in readme
