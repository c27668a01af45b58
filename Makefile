# Two commands do all of the set-up: `make run` and `make test`.
# Each first runs the set-up step when it is missing or out of date: .venv installed from the lock
# file of this machine's architecture (requirements/lock-$(uname -m).txt: the exact versions the
# suite passed with; stamp .venv/.installed), then (stamp .venv/.set-up, again after a source
# change) the simulated helmet's place model made (`omnihelm train --sim`, cached in
# ~/.cache/omnihelm) and every numba kernel compiled into the cache (`omnihelm warm-up`), so that
# `omnihelm run` only loads them. `make lock` refreshes both lock files from pyproject.toml (then
# run `make test` and commit requirements/).
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
SETUP := $(VENV)/.set-up
ARCH := $(shell uname -m)
LOCK := requirements/lock-$(ARCH).txt
#: the architectures locked: a PC or CI (x86_64) and the helmet's Raspberry Pi 5 class board
LOCK_ARCHS := x86_64 aarch64
LOCK_PYTHON := 3.11
# what the place model and the numba cache are made from: a change sets the step up again
SOURCES := $(shell find hal pipeline sim -name '*.py' -not -path 'pipeline/eval/*')

.PHONY: run test lint lock clean

$(STAMP): pyproject.toml $(LOCK)
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11)' 2>/dev/null || \
		{ echo "omnihelm needs Python >= 3.11 as $(PYTHON) (make PYTHON=python3.12 ...)"; exit 2; }
	@[ -x $(VENV)/bin/python ] || $(PYTHON) -m venv $(VENV) || \
		{ echo "cannot create $(VENV): install Python's venv module (Debian: python3-venv)"; exit 2; }
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -r $(LOCK)
	$(VENV)/bin/python -m pip install --quiet --no-deps -e .
	touch $(STAMP)

$(SETUP): $(STAMP) $(SOURCES)
	$(VENV)/bin/omnihelm train --sim
	$(VENV)/bin/omnihelm warm-up
	touch $(SETUP)

requirements/lock-%.txt:
	@echo "no lock file $@ for this machine's architecture ($*): the locked ones are" \
		"$(LOCK_ARCHS:%=requirements/lock-%.txt); add $* to LOCK_ARCHS and run 'make lock'"; \
		exit 2

# The main job on its embedded default: `omnihelm run`, the whole product on the simulated helmet
# (camera, IMU and GPS of a walk through building 1 read through the HAL in real time, the
# pipeline's stages, events on the terminal), bounded to the route's 300 frames (30 s), recorded
# with its results for Foxglove; then a picture of what was simulated.
run: $(SETUP)
	$(VENV)/bin/omnihelm train --sim  # a no-op unless the cached model was deleted
	mkdir -p runs
	$(VENV)/bin/omnihelm run --max-frames 300 --record runs/helmet-sim.mcap --force
	$(VENV)/bin/omnihelm sim --building 1 --preview runs/helmet-sim.png --preview-frame 40

test: $(SETUP)
	$(VENV)/bin/python -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# Refresh the lock files: the newest versions pyproject.toml allows, for each architecture (uv
# resolves for a platform other than its own), then check that every locked package has a wheel
# for the helmet's board (nothing to build there). Needs $(VENV) for uv.
lock:
	[ -x $(VENV)/bin/python ] || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet uv
	for arch in $(LOCK_ARCHS); do \
		$(VENV)/bin/uv pip compile pyproject.toml --extra test --quiet --upgrade \
			--python-platform $$arch-unknown-linux-gnu --python-version $(LOCK_PYTHON) \
			-o requirements/lock-$$arch.txt || exit 1; \
	done
	rm -rf $(VENV)/lock-check
	$(VENV)/bin/python -m pip install --quiet --dry-run --ignore-installed --no-deps \
		--only-binary=:all: --python-version $(LOCK_PYTHON) --target $(VENV)/lock-check \
		--platform manylinux_2_28_aarch64 --platform manylinux_2_17_aarch64 \
		--platform linux_aarch64 -r requirements/lock-aarch64.txt
	@echo "lock files refreshed: run 'make test' and commit requirements/"

clean:
	rm -rf $(VENV) build *.egg-info
