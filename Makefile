# ur10rl: `make test` installs what it needs into .venv and runs the checks; `make bench` the benchmarks.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install test lint format bench train urdf clean

install: $(STAMP)

# Re-installs only when the dependency pins or the package metadata change.
$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[all,dev]'
	touch $(STAMP)

lint: install
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: install
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

test: lint
	$(PY) scripts/make_urdf.py --check
	$(PY) -m pytest -q

# The main job: PPO on the kinematic env (ARGS=curriculum=paper: the paper's stages), then a held-out
# evaluation and the export.
train: install
	$(VENV)/bin/ur10rl-train $(ARGS)

bench: install
	@for b in scripts/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

urdf: install
	$(PY) scripts/make_urdf.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .hypothesis outputs multirun
