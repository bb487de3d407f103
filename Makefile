# islandgp: the documented entry points. Every target installs into .venv when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PY     := $(BIN)/python
export PYTHONUNBUFFERED := 1

.PHONY: install run test verify bench lint format rooms clean browser

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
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

## test: the whole test suite (fast pass, then the evaluator tests with NUMBA_DISABLE_JIT=1)
test: $(STAMP) browser
	$(BIN)/pytest -q -m "not slow and not docker"
	NUMBA_DISABLE_JIT=1 $(BIN)/pytest -q -m "nojit" -p no:cacheprovider

## verify: the longer checks (2,000 programs against the oracle over all bundled rooms)
verify: $(STAMP)
	$(BIN)/pytest -q -m slow

## bench: speed figures, printed (never asserted)
bench: $(STAMP)
	$(PY) -m benchmarks.engine
	$(PY) -m benchmarks.islands
	$(PY) -m benchmarks.coordinator

## lint: ruff
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

## rooms: regenerate the bundled room files (identical output for the same generator)
rooms: $(STAMP)
	$(PY) -m rooms.generate

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
