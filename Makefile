# Two commands do all of the set-up: `make run` and `make test`.
# Each creates or refreshes .venv from pyproject.toml before it runs.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: run test lint clean

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; assert sys.version_info >= (3, 11)' 2>/dev/null || \
		{ echo "omnihelm needs Python >= 3.11 as $(PYTHON) (make PYTHON=python3.12 ...)"; exit 2; }
	$(PYTHON) -m venv $(VENV) || \
		{ echo "cannot create $(VENV): install Python's venv module (Debian: python3-venv)"; exit 2; }
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The main job on its embedded default: `omnihelm run`, the whole product on the simulated helmet
# (camera, IMU and GPS of a walk through building 1 read through the HAL in real time, the
# pipeline's stages, events on the terminal), bounded to the route's 300 frames (30 s), recorded
# with its results for Foxglove; then a picture of what was simulated.
run: $(STAMP)
	mkdir -p runs
	$(VENV)/bin/omnihelm run --max-frames 300 --record runs/helmet-sim.mcap --force
	$(VENV)/bin/omnihelm sim --building 1 --preview runs/helmet-sim.png --preview-frame 40

test: $(STAMP)
	$(VENV)/bin/python -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

clean:
	rm -rf $(VENV) build *.egg-info
