# gv: the two commands of the README, plus lint. Each bootstraps the environment first
# (scripts/setup-env.sh is idempotent: Debian packages, a venv, pinned pip packages).
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.gv-installed

.PHONY: all setup demo test lint format bench clean

all: test

$(STAMP): pyproject.toml constraints.txt scripts/setup-env.sh
	GV_VENV=$(VENV) ./scripts/setup-env.sh

setup: $(STAMP)

# The main job: bake a hypertexture torus and render it to out/ as EXR and PNG, on PoCL
# (the CPU OpenCL device; GV_DEVICE=nvidia picks a GPU).
demo: $(STAMP)
	@mkdir -p out
	$(VENV)/bin/gv-bake hypertexture --shape torus --max-depth 5 -o out/torus.gvo
	$(VENV)/bin/gv-bake info out/torus.gvo
	$(VENV)/bin/gv-render out/torus.gvo --width 768 --height 512 --camera orbit:3.2,20,35 -o out/torus.exr
	$(VENV)/bin/gv-render out/torus.gvo --width 768 --height 512 --camera orbit:3.2,20,35 -o out/torus.png

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

test: $(STAMP) lint
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) bench/run_all.py

clean:
	rm -rf out build *.egg-info .pytest_cache .mypy_cache .ruff_cache
