# Two commands do all the set-up on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: run test lint bench clean

$(VENV): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(VENV)

# The main job: plan IRIDIUM 148 over the Prague station from the bundled data. Its arguments
# live in docs/make_run.args so that the README's copy of the output is checked by the tests.
run: $(VENV)
	eval $(BIN)/leosteer $$(cat docs/make_run.args)

test: $(VENV)
	$(BIN)/python -m pytest

lint: $(VENV)
	$(BIN)/ruff check src tests bench
	$(BIN)/mypy

bench: $(VENV)
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) report build *.egg-info
