"""The deployment files: Kubernetes manifests checked offline against a fixed Kubernetes
schema and against each other (secrets, selectors, ports, commands), and the Slurm batch
script run for real on this machine with shim `srun` and `scontrol`."""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import signal
import socket
import stat
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from islandgp.common.settings import JobSpec
from islandgp.island.local_processes import free_ports

kubernetes_validate = pytest.importorskip(
    "kubernetes_validate", reason="kubernetes-validate is a dev dependency: pip install -e '.[dev]'"
)

ROOT = Path(__file__).resolve().parent.parent
K8S = ROOT / "deploy" / "kubernetes"
SBATCH = ROOT / "deploy" / "slurm" / "islandgp.sbatch"
DOCS = ROOT / "docs" / "deploy.md"
DEPLOY_SECTION = "## Deploying beyond one machine"
ISLANDGP = shutil.which("islandgp", path=str(Path(sys.executable).parent))
# the Kubernetes version the manifests must be valid for (the schemas ship with the package)
K8S_VERSION = "1.32.0"
# not applied by `kubectl apply -k`: it would overwrite the real secrets with placeholders
SECRETS_TEMPLATE = "secrets.example.yaml"
WORKLOADS = {"Deployment", "StatefulSet", "DaemonSet", "Job"}
PLACEHOLDER = "REPLACE-ME"


def _docs(path: Path) -> list[dict]:
    return [d for d in yaml.safe_load_all(path.read_text()) if d is not None]


MANIFEST_FILES = sorted(p for p in K8S.glob("*.yaml") if p.name != "kustomization.yaml")
MANIFESTS = [(p.name, d) for p in MANIFEST_FILES for d in _docs(p)]


def _of(kind: str) -> list[dict]:
    return [d for _, d in MANIFESTS if d["kind"] == kind]


def _named(kind: str, name: str) -> dict:
    found = [d for d in _of(kind) if d["metadata"]["name"] == name]
    assert len(found) == 1, f"{len(found)} {kind} named {name}"
    return found[0]


def _workloads() -> list[dict]:
    return [d for _, d in MANIFESTS if d["kind"] in WORKLOADS]


def _pod_specs() -> list[tuple[str, dict]]:
    """(workload name, pod template) of every workload."""
    return [(d["metadata"]["name"], d["spec"]["template"]) for d in _workloads()]


def _containers(pod: dict) -> list[dict]:
    spec = pod["spec"]
    return [*spec.get("initContainers", []), *spec["containers"]]


def _main_container(workload: str) -> dict:
    return _named("Deployment", workload)["spec"]["template"]["spec"]["containers"][0]


def _flag(args: list[str], flag: str) -> str:
    assert flag in args, f"{flag} missing from {args}"
    return args[args.index(flag) + 1]


def _endpoint(ep: str) -> tuple[str, int]:
    proto, _, rest = ep.partition("/")
    assert proto == "tcp", ep
    host, _, port = rest.rpartition(":")
    return host, int(port)


def _service_port(name: str, port: int) -> dict:
    svc = _named("Service", name)
    ports = [p for p in svc["spec"]["ports"] if p["port"] == port]
    assert ports, f"Service {name} has no port {port}"
    return ports[0]


def _container_port(container: dict, ref) -> int:
    """A numbered port, or the number of a named container port."""
    if isinstance(ref, int):
        assert ref in [p["containerPort"] for p in container.get("ports", [])], ref
        return ref
    named = [p["containerPort"] for p in container.get("ports", []) if p.get("name") == ref]
    assert named, f"container {container['name']} has no port named {ref}"
    return named[0]


def _matches(selector: dict, labels: dict) -> bool:
    return all(labels.get(k) == v for k, v in selector.items())


def _matches_expressions(exprs: list[dict], labels: dict) -> bool:
    for e in exprs:
        assert e["operator"] in ("In", "NotIn", "Exists", "DoesNotExist"), e
        value = labels.get(e["key"])
        ok = {
            "In": value in e.get("values", []),
            "NotIn": value not in e.get("values", []),
            "Exists": e["key"] in labels,
            "DoesNotExist": e["key"] not in labels,
        }[e["operator"]]
        if not ok:
            return False
    return True


# --- Kubernetes: schema -------------------------------------------------------------------


@pytest.mark.parametrize(
    "name,doc", MANIFESTS, ids=[f"{n}:{d['kind']}/{d['metadata']['name']}" for n, d in MANIFESTS]
)
def test_manifest_is_valid_for_the_kubernetes_schema(name, doc):
    """Every object under deploy/kubernetes validates, strictly (no unknown fields), against
    the Kubernetes schema of K8S_VERSION, offline."""
    kubernetes_validate.validate(doc, K8S_VERSION, strict=True)


def test_the_validation_catches_a_broken_manifest():
    """The schema check is armed: a misspelt field and a wrong type are both refused."""
    worker = _named("Deployment", "worker")
    misspelt = copy.deepcopy(worker)
    misspelt["spec"]["template"]["spec"]["containers"][0]["comand"] = ["islandgp"]
    wrong_type = copy.deepcopy(worker)
    wrong_type["spec"]["replicas"] = "five"
    for bad in (misspelt, wrong_type):
        with pytest.raises(kubernetes_validate.ValidationError):
            kubernetes_validate.validate(bad, K8S_VERSION, strict=True)


def test_kustomization_lists_every_manifest_but_the_secrets_template():
    """`kubectl apply -k` applies every manifest, and never the placeholder secrets; where
    kubectl is installed its kustomize render validates too."""
    kustomization = yaml.safe_load((K8S / "kustomization.yaml").read_text())
    resources = kustomization["resources"]
    assert len(resources) == len(set(resources))
    expected = {p.name for p in MANIFEST_FILES} - {SECRETS_TEMPLATE}
    assert set(resources) == expected
    assert kustomization["namespace"] == "islandgp"
    assert {d["metadata"].get("namespace") for _, d in MANIFESTS if d["kind"] != "Namespace"} == {
        "islandgp"
    }
    kubectl = shutil.which("kubectl")
    if kubectl is None:
        return  # the files themselves are validated above
    rendered = subprocess.run(
        [kubectl, "kustomize", str(K8S)], capture_output=True, text=True, timeout=60
    )
    assert rendered.returncode == 0, rendered.stderr
    docs = [d for d in yaml.safe_load_all(rendered.stdout) if d]
    assert sorted((d["kind"], d["metadata"]["name"]) for d in docs) == sorted(
        (d["kind"], d["metadata"]["name"]) for n, d in MANIFESTS if n != SECRETS_TEMPLATE
    )
    for d in docs:
        kubernetes_validate.validate(d, K8S_VERSION, strict=True)
        assert d["kind"] != "Secret"


# --- Kubernetes: the objects agree with each other ----------------------------------------


def _secret_keys() -> dict[str, set[str]]:
    return {
        s["metadata"]["name"]: set(s.get("stringData", {})) | set(s.get("data", {}))
        for s in _of("Secret")
    }


def _secret_refs(pod: dict) -> set[tuple[str, str | None]]:
    refs = set()
    for c in _containers(pod):
        for e in c.get("env", []):
            ref = e.get("valueFrom", {}).get("secretKeyRef")
            if ref:
                refs.add((ref["name"], ref["key"]))
        for e in c.get("envFrom", []):
            if "secretRef" in e:
                refs.add((e["secretRef"]["name"], None))
    for v in pod["spec"].get("volumes", []):
        if "secret" in v:
            refs.add((v["secret"]["secretName"], None))
    return refs


def test_every_referenced_secret_key_exists():
    """Every secretKeyRef names a Secret of the template that has that key."""
    keys = _secret_keys()
    refs = set().union(*(_secret_refs(pod) for _, pod in _pod_specs()))
    assert refs
    for name, key in refs:
        assert name in keys, f"Secret {name} is referenced but not in {SECRETS_TEMPLATE}"
        assert key is None or key in keys[name], f"Secret {name} has no key {key}"


def _create_secret_commands(text: str) -> dict[str, set[str]]:
    """`kubectl ... create secret generic NAME --from-literal=KEY=...` lines of a text."""
    text = text.replace("\\\n", " ")
    found: dict[str, set[str]] = {}
    for m in re.finditer(r"create secret generic ([\w-]+)(.*)", text):
        found.setdefault(m.group(1), set()).update(re.findall(r"--from-literal=([\w-]+)=", m[2]))
    return found


def _deploy_section() -> str:
    text = DOCS.read_text()
    assert DEPLOY_SECTION in text, f"docs/deploy.md has no section {DEPLOY_SECTION!r}"
    return text.split(DEPLOY_SECTION, 1)[1].split("\n## ", 1)[0]


def test_the_docs_deploy_fifty_islands_three_ways_with_security_on():
    """docs/deploy.md's short deployment section runs the 50-island job with compose (one
    worker of 5 slots per machine), Kubernetes (`kubectl apply -k`) and Slurm (`sbatch -N 10`), with
    the REST token and both Zenoh passwords; every deployment file it names exists."""
    text = _deploy_section()
    for needed in (
        "docker/worker-only.yml -f deploy/compose/worker-slots.yml",
        "ISLANDGP_SLOTS=5",
        "kubectl apply -k deploy/kubernetes",
        "kind load docker-image islandgp:latest",
        "sbatch -N 10 --cpus-per-task=5 deploy/slurm/islandgp.sbatch job-50.json",
        "ISLANDGP_TOKEN",
        "ISLANDGP_COORDINATOR_PASSWORD",
        "ISLANDGP_WORKER_PASSWORD",
        "ISLANDGP_TLS_ROOT_CA",
    ):
        assert needed in text, needed
    spec = json.loads(re.search(r"```json\n(.*?)```", text, re.S).group(1))
    assert JobSpec.model_validate(spec).islands == 50
    named = set(re.findall(r"(?:deploy|docker)/[\w./-]*\w", text))
    assert named
    for path in named:
        assert (ROOT / path).exists(), path


def test_the_documented_secret_commands_create_the_referenced_secrets():
    """The `kubectl create secret` commands (in the template, in docs/deploy.md and in its
    short deployment section alone) create exactly the secrets and keys the pods read,
    from generated values."""
    keys = _secret_keys()
    sources = [(K8S / SECRETS_TEMPLATE).read_text(), _deploy_section()]
    sources += [DOCS.read_text()] if DOCS.exists() else []
    for source, text in zip(
        ("template", "deploy section", "docs/deploy.md"), sources, strict=False
    ):
        assert _create_secret_commands(text) == keys, source
        for value in re.findall(r"--from-literal=[\w-]+=(\S+)", text):
            assert value.startswith(('"$(', "$(", '"$')), f"{source}: a literal secret {value}"


def test_each_pod_sees_only_its_own_secrets():
    """Workers read the worker password only; the token stays with the coordinator."""
    refs = {name: _secret_refs(pod) for name, pod in _pod_specs()}
    assert refs["worker"] == {("islandgp-worker", "zenoh-password")}
    assert refs["coordinator"] == {
        ("islandgp-coordinator", "token"),
        ("islandgp-coordinator", "zenoh-password"),
    }
    assert refs["router"] == {
        ("islandgp-coordinator", "zenoh-password"),
        ("islandgp-worker", "zenoh-password"),
    }


def test_selectors_match_the_pod_templates():
    """Each workload's selector matches its own template, each Service's selector matches
    exactly one workload's pods and its targetPort names a port of them, and the router's
    NetworkPolicy admits the coordinator and the workers."""
    pods = _pod_specs()
    for workload in _workloads():
        labels = workload["spec"]["template"]["metadata"]["labels"]
        assert _matches(workload["spec"]["selector"]["matchLabels"], labels)
    for svc in _of("Service"):
        matching = [
            (n, p) for n, p in pods if _matches(svc["spec"]["selector"], p["metadata"]["labels"])
        ]
        assert [n for n, _ in matching] == [svc["metadata"]["name"]], svc["metadata"]["name"]
        container = matching[0][1]["spec"]["containers"][0]
        for port in svc["spec"]["ports"]:
            _container_port(container, port["targetPort"])
    labels = {n: p["metadata"]["labels"] for n, p in pods}
    for policy in _of("NetworkPolicy"):
        targets = [
            n for n in labels if _matches(policy["spec"]["podSelector"]["matchLabels"], labels[n])
        ]
        assert targets == ["router"]
        (rule,) = policy["spec"]["ingress"]
        allowed = {
            n
            for n in labels
            for peer in rule["from"]
            if _matches_expressions(peer["podSelector"].get("matchExpressions", []), labels[n])
            and _matches(peer["podSelector"].get("matchLabels", {}), labels[n])
        }
        assert allowed == {"coordinator", "worker"}
        assert [p["port"] for p in rule["ports"]] == [7447]


def test_ports_agree_with_the_commands():
    """The router listens where its Service points, the coordinator serves HTTP where its
    Service and probes point, and everyone connects to the router's Service port."""
    router = _main_container("router")
    assert router["args"][0] == "router"
    host, zenoh_port = _endpoint(_flag(router["args"], "--listen"))
    assert host == "0.0.0.0"
    assert _container_port(router, _service_port("router", zenoh_port)["targetPort"]) == zenoh_port

    coordinator = _main_container("coordinator")
    http_port = int(_flag(coordinator["args"], "--port"))
    assert _flag(coordinator["args"], "--host") == "0.0.0.0"
    assert (
        _container_port(coordinator, _service_port("coordinator", 8080)["targetPort"]) == http_port
    )
    for probe in ("readinessProbe", "livenessProbe"):
        get = coordinator[probe]["httpGet"]
        assert get["path"] == "/health"
        assert _container_port(coordinator, get["port"]) == http_port

    for name in ("coordinator", "worker"):
        container = _main_container(name)
        host, port = _endpoint(_flag(container["args"], "--connect"))
        assert (host, port) == ("router", zenoh_port), name
        _service_port(host, port)
        # the init container waits for that same address
        pod = _named("Deployment", name)["spec"]["template"]
        for init in pod["spec"].get("initContainers", []):
            assert f'("{host}", {port})' in " ".join(init["command"])


def test_the_coordinator_runs_as_in_compose_with_its_data_on_a_volume():
    """The coordinator's arguments are docker-compose.yml's, its --db lies on a volume
    backed by the PersistentVolumeClaim, and it is never run twice on the same file."""
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    coordinator = _main_container("coordinator")
    assert coordinator["command"] == ["islandgp"]
    assert coordinator["args"] == compose["services"]["coordinator"]["command"]
    assert _flag(coordinator["args"], "--user") == "coordinator"
    db = _flag(coordinator["args"], "--db")
    deployment = _named("Deployment", "coordinator")
    assert deployment["spec"]["replicas"] == 1
    assert deployment["spec"]["strategy"]["type"] == "Recreate"
    volumes = {v["name"]: v for v in deployment["spec"]["template"]["spec"]["volumes"]}
    mounts = [m for m in coordinator["volumeMounts"] if db.startswith(m["mountPath"] + "/")]
    assert len(mounts) == 1
    claim = volumes[mounts[0]["name"]]["persistentVolumeClaim"]["claimName"]
    _named("PersistentVolumeClaim", claim)


def test_workers_have_slots_and_one_cpu_per_slot():
    """The worker command has --slots N, authenticates as `worker`, and requests and is
    limited to N CPUs."""
    worker = _main_container("worker")
    assert worker["args"][0] == "worker"
    assert _flag(worker["args"], "--user") == "worker"
    slots = int(_flag(worker["args"], "--slots"))
    assert slots >= 1
    for bound in ("requests", "limits"):
        cpu = str(worker["resources"][bound]["cpu"])
        cores = int(cpu[:-1]) / 1000 if cpu.endswith("m") else float(cpu)
        assert cores == slots, f"{bound}.cpu {cpu} for --slots {slots}"


def _json_patch(doc: dict, ops: list[dict]) -> dict:
    """The `test` and `replace` operations of RFC 6902, enough for the overlay."""
    doc = copy.deepcopy(doc)
    for op in ops:
        *parents, last = [int(p) if p.isdigit() else p for p in op["path"].split("/")[1:]]
        node = doc
        for p in parents:
            node = node[p]
        if op["op"] == "test":
            assert node[last] == op["value"], op
        else:
            assert op["op"] == "replace", op
            node[last] = op["value"]
    return doc


def test_the_five_slot_overlay_gives_ten_workers_of_five_cpus():
    """deploy/kubernetes-five-slots turns the workers into 10 pods of --slots 5 with 5 CPUs
    each (rendered by kubectl kustomize where installed, else its patch applied here)."""
    overlay = ROOT / "deploy" / "kubernetes-five-slots"
    kustomization = yaml.safe_load((overlay / "kustomization.yaml").read_text())
    assert kustomization["resources"] == ["../kubernetes"]
    (patch,) = kustomization["patches"]
    assert patch["target"] == {"kind": "Deployment", "name": "worker"}
    worker = _json_patch(_named("Deployment", "worker"), yaml.safe_load(patch["patch"]))
    (replicas,) = kustomization["replicas"]
    worker["spec"]["replicas"] = replicas["count"]
    kubectl = shutil.which("kubectl")
    if kubectl:
        rendered = subprocess.run(
            [kubectl, "kustomize", str(overlay)], capture_output=True, text=True, timeout=60
        )
        assert rendered.returncode == 0, rendered.stderr
        (worker,) = [
            d
            for d in yaml.safe_load_all(rendered.stdout)
            if d and d["kind"] == "Deployment" and d["metadata"]["name"] == "worker"
        ]
    kubernetes_validate.validate(worker, K8S_VERSION, strict=True)
    container = worker["spec"]["template"]["spec"]["containers"][0]
    assert worker["spec"]["replicas"] * int(_flag(container["args"], "--slots")) == 50
    assert _flag(container["args"], "--slots") == "5"
    assert container["resources"]["requests"]["cpu"] == "5"
    assert container["resources"]["limits"]["cpu"] == "5"


def test_the_compose_slots_override_passes_slots_to_the_worker():
    """deploy/compose/worker-slots.yml adds ISLANDGP_SLOTS (required) to the worker of
    docker/worker-only.yml, keeping its command and password (docker-compose config
    merges the two where docker-compose is installed)."""
    override = yaml.safe_load((ROOT / "deploy" / "compose" / "worker-slots.yml").read_text())
    base = yaml.safe_load((ROOT / "docker" / "worker-only.yml").read_text())
    assert set(override["services"]) == set(base["services"]) == {"island"}
    env = override["services"]["island"]["environment"]
    assert env == {"ISLANDGP_SLOTS": env["ISLANDGP_SLOTS"]}
    assert env["ISLANDGP_SLOTS"].startswith("${ISLANDGP_SLOTS:?")
    compose = shutil.which("docker-compose")
    if compose is None:
        return
    merged = subprocess.run(
        [
            compose,
            "-f",
            "docker/worker-only.yml",
            "-f",
            "deploy/compose/worker-slots.yml",
            "config",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        env={
            **os.environ,
            "ISLANDGP_ROUTER": "tcp/10.0.0.5:7447",
            "ISLANDGP_WORKER_PASSWORD": "placeholder",
            "ISLANDGP_SLOTS": "5",
        },
    )
    assert merged.returncode == 0, merged.stderr
    island = yaml.safe_load(merged.stdout)["services"]["island"]
    assert island["command"][:2] == ["worker", "--connect"]
    assert island["environment"] == {"ISLANDGP_PASSWORD": "placeholder", "ISLANDGP_SLOTS": "5"}


def test_the_router_gets_its_users_from_the_secrets():
    """ISLANDGP_ZENOH_USERS is built from the two secret passwords by $(VAR) expansion,
    which Kubernetes only does for variables defined before it."""
    env = _main_container("router")["env"]
    names = [e["name"] for e in env]
    users = env[names.index("ISLANDGP_ZENOH_USERS")]["value"]
    refs = re.findall(r"\$\((\w+)\)", users)
    assert re.fullmatch(r"coordinator:\$\(\w+\),worker:\$\(\w+\)", users), users
    for ref in refs:
        assert ref in names[: names.index("ISLANDGP_ZENOH_USERS")]
        assert "secretKeyRef" in env[names.index(ref)]["valueFrom"]


def test_pods_run_unprivileged_from_the_local_image():
    """Every container suits the namespace's `restricted` pod security level and uses the
    side-loaded islandgp image without pulling it."""
    namespace = _named("Namespace", "islandgp")
    assert namespace["metadata"]["labels"]["pod-security.kubernetes.io/enforce"] == "restricted"
    for name, pod in _pod_specs():
        spec = pod["spec"]
        assert spec["securityContext"]["runAsNonRoot"] is True, name
        assert spec["securityContext"]["seccompProfile"]["type"] == "RuntimeDefault", name
        assert spec["automountServiceAccountToken"] is False, name
        assert spec["enableServiceLinks"] is False, name  # no stray *_PORT variables
        for c in _containers(pod):
            assert c["image"].split(":")[0] == "islandgp", c["name"]
            assert c["imagePullPolicy"] == "IfNotPresent", c["name"]
            assert c["securityContext"]["allowPrivilegeEscalation"] is False, c["name"]
            assert c["securityContext"]["capabilities"]["drop"] == ["ALL"], c["name"]
            assert {"requests", "limits"} <= set(c["resources"]), c["name"]


SECRET_NAME = re.compile(r"TOKEN|PASSWORD|USERS|SECRET|CREDENTIAL", re.I)
# long runs of base64/urlsafe characters with upper case, lower case and digits
SECRET_LOOKING = re.compile(r"(?<![\w/+-])[A-Za-z0-9+/_-]{16,}={0,2}(?![\w/+=-])")


def _real_looking(word: str) -> bool:
    return (
        not word.startswith(PLACEHOLDER)
        and re.search(r"[a-z]", word) is not None
        and re.search(r"[A-Z]", word) is not None
        and re.search(r"[0-9]", word) is not None
    )


def test_no_manifest_holds_a_secret():
    """Secrets come from Secret objects only: no secret-named variable has a literal
    value, the template's values are placeholders (no base64 `data`), and no deployment
    file or the deploy guide contains anything that looks like a generated secret."""
    for name, pod in _pod_specs():
        for c in _containers(pod):
            for e in c.get("env", []):
                if SECRET_NAME.search(e["name"]) and "value" in e:
                    literal = re.sub(r"\$\(\w+\)", "", e["value"])
                    assert literal in ("coordinator:,worker:",), f"{name}: {e['name']} literal"
    for secret in _of("Secret"):
        assert "data" not in secret, "base64 data hides what is in it: use stringData"
        for key, value in secret["stringData"].items():
            assert value.startswith(PLACEHOLDER), f"{secret['metadata']['name']}.{key}"
    files = [p for p in (ROOT / "deploy").rglob("*") if p.is_file()]
    files += [DOCS] if DOCS.exists() else []
    for path in files:
        words = [w for w in SECRET_LOOKING.findall(path.read_text()) if _real_looking(w)]
        assert not words, f"{path.relative_to(ROOT)}: {words}"


def test_secret_scan_recognises_a_generated_token():
    """The scan above is armed: a token_urlsafe(18) value is flagged, words are not."""
    assert _real_looking("Qm3x_V8kP2aL9wZr4TnB7yHc")
    assert not _real_looking("REPLACE-ME-worker-zenoh-password")
    assert not _real_looking("ISLANDGP_COORDINATOR_PASSWORD")


# --- Slurm --------------------------------------------------------------------------------


def test_the_batch_script_parses_and_asks_for_its_resources():
    """bash -n accepts the script (and shellcheck, where installed, finds no warning);
    its #SBATCH header asks for nodes, one task per node, CPUs per task and a time."""
    r = subprocess.run(["bash", "-n", str(SBATCH)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    shellcheck = shutil.which("shellcheck")
    if shellcheck:
        r = subprocess.run(
            [shellcheck, "-S", "warning", str(SBATCH)], capture_output=True, text=True
        )
        assert r.returncode == 0, r.stdout
    header = dict(re.findall(r"^#SBATCH --([\w-]+)(?:=(\S+))?", SBATCH.read_text(), re.M))
    assert {"nodes", "ntasks-per-node", "cpus-per-task", "time"} <= set(header)
    assert header["ntasks-per-node"] == "1"
    assert os.access(SBATCH, os.X_OK)


SRUN = """#!/bin/bash
# shim: srun's options dropped, the command run here as Slurm's single task
while [[ $# -gt 0 && $1 == -* ]]; do shift; done
export SLURM_STEP_ID=0 SLURM_PROCID=0 SLURM_LOCALID=0 SLURM_NODEID=0
exec "$@"
"""
SCONTROL = """#!/bin/bash
[[ $1 == show && $2 == hostnames ]] || { echo "scontrol shim: $*" >&2; exit 1; }
tr ',' '\\n' <<<"$3"
"""


def _slurm_env(tmp: Path, cpus: int = 2) -> dict:
    """A 1-node allocation on 127.0.0.1, as Slurm sets it for the batch script."""
    shims = tmp / "bin"
    shims.mkdir(exist_ok=True)
    for name, text in (("srun", SRUN), ("scontrol", SCONTROL)):
        (shims / name).write_text(text)
        (shims / name).chmod(0o755)
    (tmp / "submit").mkdir(exist_ok=True)
    (tmp / "node-tmp").mkdir(exist_ok=True)
    http_port, zenoh_port = free_ports(2)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("ISLANDGP_", "SLURM"))}
    env.update(
        PATH=os.pathsep.join([str(shims), str(Path(ISLANDGP).parent), env.get("PATH", "")]),
        TMPDIR=str(tmp / "node-tmp"),
        SLURM_JOB_ID="4242",
        SLURM_JOB_NAME="islandgp",
        SLURM_JOB_NODELIST="127.0.0.1",
        SLURM_JOB_NUM_NODES="1",
        SLURM_NNODES="1",
        SLURM_NTASKS="1",
        SLURM_NTASKS_PER_NODE="1",
        SLURM_CPUS_PER_TASK=str(cpus),
        SLURM_CPUS_ON_NODE=str(cpus),
        SLURM_SUBMIT_DIR=str(tmp / "submit"),
        SLURMD_NODENAME="127.0.0.1",
        ISLANDGP_SLURM_HTTP_HOST="127.0.0.1",
        ISLANDGP_SLURM_HTTP_PORT=str(http_port),
        ISLANDGP_SLURM_ZENOH_PORT=str(zenoh_port),
    )
    return env


def _spec(tmp: Path, **over) -> Path:
    spec = {
        "name": "slurm",
        "behaviour": "wall",
        "rooms": ["rect-01", "doors-04"],
        "islands": 2,
        "population": 20,
        "generations": 3,
        "seed": 1,
        "checkpoint_every": 1,
        "migration": {"interval": 1, "fraction": 0.1},
        **over,
    }
    path = tmp / "job.json"
    path.write_text(json.dumps(spec))
    return path


def _run_sbatch(args: list[str], env: dict, timeout: float) -> subprocess.CompletedProcess:
    """The script in its own process group, all of it ended if it overruns."""
    proc = subprocess.Popen(
        ["bash", str(SBATCH), *args],
        cwd=env["SLURM_SUBMIT_DIR"],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGTERM)
        out, err = proc.communicate(timeout=90)
        pytest.fail(f"the batch script ran over {timeout} s:\n{out}\n{err}")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.skipif(ISLANDGP is None, reason="the islandgp command is not installed")
def test_the_batch_script_refuses_what_cannot_run(tmp_path):
    """Without a job spec, or with more islands than the allocation has slots, the script
    exits 2 with one line saying why, before it starts anything or writes any secret."""
    env = _slurm_env(tmp_path, cpus=2)
    r = _run_sbatch([], env, timeout=30)
    assert r.returncode == 2 and "usage:" in r.stderr, r.stderr
    r = _run_sbatch([str(_spec(tmp_path, islands=3))], env, timeout=30)
    assert r.returncode == 2, r.stderr
    assert "3 islands but 1 node(s) x 2 slot(s)" in r.stderr
    assert not list((tmp_path / "submit").iterdir())


@pytest.mark.slow  # a long end-to-end run: make verify (CI runs it too)
@pytest.mark.skipif(ISLANDGP is None, reason="the islandgp command is not installed")
def test_the_batch_script_runs_a_job_to_its_results(tmp_path):
    """On a 1-node allocation (shim srun and scontrol, real processes), the script starts
    the router, the coordinator and a 2-slot worker, runs a 2-island job to the end, fetches
    its run folder, keeps the generated secrets private and leaves nothing running."""
    env = _slurm_env(tmp_path, cpus=2)
    r = _run_sbatch([str(_spec(tmp_path))], env, timeout=240)
    run_dir = tmp_path / "submit" / "islandgp-4242"
    logs = {p.name: p.read_text() for p in (run_dir / "logs").glob("*.log")}
    assert r.returncode == 0, f"{r.stdout}\n{r.stderr}\n{logs}"
    assert re.search(r"job \w+ finished", r.stdout), r.stdout
    results = run_dir / "results"
    assert (results / "best.txt").read_text().strip().startswith("(")
    assert json.loads((results / "job.json").read_text())["islands"] == 2
    secrets = run_dir / "secrets.env"
    assert stat.S_IMODE(secrets.stat().st_mode) == 0o600
    values = dict(line.split("=", 1) for line in secrets.read_text().split())
    assert set(values) == {
        "ISLANDGP_TOKEN",
        "ISLANDGP_COORDINATOR_PASSWORD",
        "ISLANDGP_WORKER_PASSWORD",
    }
    assert len(set(values.values())) == 3 and all(len(v) >= 16 for v in values.values())
    # no secret in the job's output or in the logs
    for text in [r.stdout, r.stderr, *logs.values()]:
        assert not any(v in text for v in values.values())
    # the coordinator's database was kept, and the router's port is closed again
    assert (run_dir / "islandgp.db").exists()
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", int(env["ISLANDGP_SLURM_ZENOH_PORT"])), 1)


def compose_config(*files: str, env: dict) -> dict | None:
    """The merged compose config of `files` (None where docker-compose is not installed)."""
    compose = shutil.which("docker-compose")
    if compose is None:
        return None
    args = [compose, *(a for f in files for a in ("-f", f)), "config"]
    merged = subprocess.run(
        args, cwd=ROOT, capture_output=True, text=True, timeout=60, env={**os.environ, **env}
    )
    assert merged.returncode == 0, merged.stderr
    return yaml.safe_load(merged.stdout)


def test_the_tls_override_puts_every_process_on_tls():
    """deploy/compose/tls.yml: the router listens on tls/ only, with its certificate and
    key, as the key's owner (required); the coordinator and the workers connect over
    tls/ and trust the CA; credentials stay as in docker-compose.yml. The worker-only
    override mounts the CA for workers on other machines."""
    override = yaml.safe_load((ROOT / "deploy" / "compose" / "tls.yml").read_text())
    assert set(override["services"]) == {"router", "coordinator", "island"}
    assert override["services"]["router"]["user"].startswith("${ISLANDGP_TLS_USER:?")
    secrets = {
        "ISLANDGP_TOKEN": "placeholder-token",
        "ISLANDGP_COORDINATOR_PASSWORD": "pw1",
        "ISLANDGP_WORKER_PASSWORD": "pw2",
        "ISLANDGP_TLS_USER": "1000:1000",
    }
    merged = compose_config("docker-compose.yml", "deploy/compose/tls.yml", env=secrets)
    if merged is None:
        return
    s = merged["services"]
    assert s["router"]["command"] == ["router", "--listen", "tls/0.0.0.0:7447"]
    assert s["router"]["user"] == "1000:1000"
    assert s["router"]["environment"]["ISLANDGP_TLS_KEY"] == "/tls/router.key"
    assert s["router"]["environment"]["ISLANDGP_ZENOH_USERS"] == "coordinator:pw1,worker:pw2"
    for name in ("coordinator", "island"):
        command = s[name]["command"]
        assert command[command.index("--connect") + 1] == "tls/router:7447", name
        assert s[name]["environment"]["ISLANDGP_TLS_ROOT_CA"] == "/tls/ca.pem"
        assert any(str(v).endswith(":/tls:ro") for v in s[name]["volumes"]), name
    assert s["coordinator"]["environment"]["ISLANDGP_PASSWORD"] == "pw1"
    assert any("islandgp-data" in str(v) for v in s["coordinator"]["volumes"])
    worker = compose_config(
        "docker/worker-only.yml",
        "deploy/compose/worker-tls.yml",
        env={
            "ISLANDGP_ROUTER": "tls/10.0.0.5:7447",
            "ISLANDGP_WORKER_PASSWORD": "pw2",
            "ISLANDGP_TLS_CA": "/etc/islandgp/ca.pem",
        },
    )["services"]["island"]
    assert worker["command"][:3] == ["worker", "--connect", "tls/10.0.0.5:7447"]
    assert worker["environment"]["ISLANDGP_TLS_ROOT_CA"] == "/tls/ca.pem"
    assert any("/etc/islandgp/ca.pem:/tls/ca.pem:ro" in str(v) for v in worker["volumes"])


def test_the_kernels_are_compiled_once_per_image_and_per_install():
    """The image keeps numba's cache in a folder of its own (not /tmp, which every new
    container starts empty), owned by its user, and compiles the kernels into it at build
    time as that user; `make install` compiles them too."""
    text = (ROOT / "Dockerfile").read_text()
    final = text.rsplit("\nFROM ", 1)[1]  # the runtime stage
    (cache,) = re.findall(r"NUMBA_CACHE_DIR=(\S+)", final)
    assert not cache.startswith("/tmp"), cache
    assert re.search(rf"chown islandgp [^\n]*{re.escape(cache)}", final), final
    user = final.index("USER islandgp")
    assert final.index("RUN islandgp compile") > user > final.index("NUMBA_CACHE_DIR")
    install = (ROOT / "Makefile").read_text().split("$(STAMP):", 1)[1].split("\n\n", 1)[0]
    assert "islandgp compile" in install, install
