# islandgp: the documented entry points. Every target installs into .venv when needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
PY     := $(BIN)/python
export PYTHONUNBUFFERED := 1

.PHONY: install run test verify bench lint format rooms clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

install: $(STAMP)

## run: 5 local islands over Zenoh on the learning rooms; prints the best program and its picture
run: $(STAMP)
	$(BIN)/islandgp evolve --islands 5 --rooms learning --behaviour wall --population 100 --generations 40 \
		--seed 1 --out runs/make-run

## test: the whole test suite (fast pass, then the evaluator tests with NUMBA_DISABLE_JIT=1)
test: $(STAMP)
	$(BIN)/pytest -q -m "not slow and not docker"
	NUMBA_DISABLE_JIT=1 $(BIN)/pytest -q -m "nojit" -p no:cacheprovider

## verify: the longer checks (2,000 programs against the oracle over all bundled rooms)
verify: $(STAMP)
	$(BIN)/pytest -q -m slow

## bench: speed figures, printed (never asserted)
bench: $(STAMP)
	$(PY) -m benchmarks.engine
	$(PY) -m benchmarks.islands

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
