# islandgp: the documented entry points. Every target installs into .venv when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PY     := $(BIN)/python
export PYTHONUNBUFFERED := 1

.PHONY: install run test verify bench lint format rooms clean browser wrk wheels buildings base-image image up down logs e2e

$(STAMP): pyproject.toml tests/plugin/pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	$(PY) -m pip install --quiet -e tests/plugin
	$(PY) -m islandgp.cli.prepare_buildings
	$(BIN)/islandgp compile
	@touch $(STAMP)

install: $(STAMP)

## run: coordinator + 5 local workers + the default job, live; prints the best program and its picture
run: $(STAMP)
	$(BIN)/islandgp run --workers 5 --out runs/make-run

## browser: Debian's chromium for the dashboard test (installed when root and apt-get exist)
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	  { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null; } || \
	  echo "no chromium: the dashboard browser test will be skipped"

# wrk (a C HTTP load generator) measures REST latency without eating the cores the
# coordinator needs; without it the benchmark reports its Python client's figure only
wrk:
	@command -v wrk >/dev/null || \
	  { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq wrk >/dev/null; } || \
	  echo "no wrk: the REST latency figure will come from the Python client only"

## test: the whole test suite (fast pass, its files spread over the cores, then the
## evaluator tests with NUMBA_DISABLE_JIT=1)
test: $(STAMP) browser
	$(BIN)/pytest -q -n auto --dist loadfile -m "not slow and not docker"
	NUMBA_DISABLE_JIT=1 $(BIN)/pytest -q -m "nojit" -p no:cacheprovider

## verify: the longer checks (CI runs them too): 2,000 programs against the oracle over all
## bundled rooms, real-process faults and reassignments, three network-namespace hosts
## behind a slow lossy link, 50 islands on this machine
verify: $(STAMP)
	$(BIN)/pytest -q -m slow

## bench: speed figures, printed (never asserted); benchmarks.scale: 5, 20 and 50 islands
## (message volume, coordinator CPU, ingest lag; see docs/scaling.md)
bench: $(STAMP) wrk
	$(PY) -m benchmarks.engine
	$(PY) -m benchmarks.islands
	$(PY) -m benchmarks.protocol
	$(PY) -m benchmarks.coordinator
	$(PY) -m benchmarks.scale
	$(PY) -m benchmarks.hostile

## lint: ruff (style, complexity, no print outside the CLI), mypy, and the layer contracts
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/lint-imports

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

## rooms: regenerate the bundled room files (identical output for the same generator)
rooms: $(STAMP)
	$(PY) -m islandgp.rooms.generate

## wheels: every wheel the image needs, downloaded on the host (the build then needs no network)
wheels: docker/wheels/.stamp
docker/wheels/.stamp: pyproject.toml | $(STAMP)
	$(PY) -c "import tomllib; print('\n'.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies']))" > docker/wheels/requirements.txt
	$(PY) -m pip wheel --quiet --wheel-dir docker/wheels -r docker/wheels/requirements.txt setuptools wheel
	@touch $@

## base-image: a local Debian + Python base image (for machines without a registry; cached)
base-image:
	docker/build-base-image.sh islandgp-base:bookworm

## buildings: the real buildings' rooms (prepared by make install) copied for the image
buildings: $(STAMP)
	rm -rf docker/buildings/buildings-v*
	cp -r "$$($(PY) -c 'from islandgp.rooms.buildings import prepared_dir; print(prepared_dir())')" docker/buildings/

## image: the islandgp image from the local base image, the host's wheels and the rooms
image: wheels base-image buildings
	docker build --quiet --network none --build-arg BASE_IMAGE=islandgp-base:bookworm -t islandgp:latest .

ISLANDS ?= 5
# each secret: its environment variable, or one generated once into a private file
secret = $${$(1):-$$(test -f .$(2) || (umask 077; $(PYTHON) -c "import secrets; print(secrets.token_urlsafe(18))" > .$(2)); cat .$(2))}
TOKEN = $(call secret,ISLANDGP_TOKEN,islandgp-token)
SECRETS = ISLANDGP_TOKEN=$(TOKEN) \
	ISLANDGP_COORDINATOR_PASSWORD=$(call secret,ISLANDGP_COORDINATOR_PASSWORD,islandgp-coordinator-password) \
	ISLANDGP_WORKER_PASSWORD=$(call secret,ISLANDGP_WORKER_PASSWORD,islandgp-worker-password)

# TLS=1: every process talks to the router over TLS (deploy/compose/tls.yml), with a CA
# and router certificate made once into .islandgp-tls/ (TLS_NAMES: the router's other
# names or addresses, those that workers on other machines connect to)
TLS ?=
TLS_NAMES ?=
COMPOSE = docker-compose $(if $(TLS),-f docker-compose.yml -f deploy/compose/tls.yml)
TLS_ENV = $(if $(TLS),ISLANDGP_TLS_USER=$$(id -u):$$(id -g))

## up: the compose stack with ISLANDS workers (make up ISLANDS=5; TLS=1 for TLS); prints the token
up: image
	$(if $(TLS),deploy/compose/make-certs.sh .islandgp-tls $(TLS_NAMES))
	$(SECRETS) $(TLS_ENV) $(COMPOSE) up -d --scale island=$(ISLANDS)
	@echo "dashboard: http://127.0.0.1:$${ISLANDGP_PORT:-8080}/  token: $(TOKEN)"
	@echo "workers on other machines: ISLANDGP_WORKER_PASSWORD is in .islandgp-worker-password"
	$(if $(TLS),@echo "TLS: workers on other machines need .islandgp-tls/ca.pem (deploy/compose/worker-tls.yml)")

down:
	$(SECRETS) $(TLS_ENV) $(COMPOSE) down

logs:
	$(SECRETS) $(TLS_ENV) $(COMPOSE) logs --tail=100 -f

## e2e: the Docker end-to-end test (builds the images, runs the real compose file)
e2e: $(STAMP)
	CI=$${CI:-} $(BIN)/pytest -q -m docker -p no:cacheprovider

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
