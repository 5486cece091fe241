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

# The main job: plan IRIDIUM 148 over the Prague station from the bundled data.
run: $(VENV)
	$(BIN)/leosteer plan --satellite "IRIDIUM 148" --station 50.10277778,14.39222222,243 \
	    --start 2023-03-24T00:00:00Z --end 2023-03-27T00:00:00Z \
	    --rotator spid-ras --beamwidth 10 --report report

test: $(VENV)
	$(BIN)/python -m pytest

lint: $(VENV)
	$(BIN)/ruff check src tests bench
	$(BIN)/mypy

bench: $(VENV)
	for b in bench/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) report build *.egg-info
