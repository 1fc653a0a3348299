# Two commands after cloning: `make train` (set up + main job) and `make test` (set up + test suite).
# Set-up is a local virtualenv in .venv; torch is installed first, explicitly, as a CPU build (2.13.0):
# an unpinned torch would pull a CUDA build of several GB.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
TORCH ?= torch==2.13.0
PIP_FLAGS ?= -q --disable-pip-version-check

.PHONY: setup train demo test bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install $(PIP_FLAGS) "$(TORCH)"
	$(PY) -m pip install $(PIP_FLAGS) -e ".[test]"
	touch $@

setup: $(VENV)/.installed

# the default experiment: 3 landmarks, gcg, beta 2 (torchrl_decimsap/conf/config.yaml); extra Hydra overrides via ARGS="..."
train: setup
	$(PY) -m torchrl_decimsap.train $(ARGS)

demo: setup
	$(PY) -m torchrl_decimsap.demo

test: setup
	$(PY) -m pytest

bench: setup
	$(PY) -m torchrl_decimsap.bench env
	$(PY) -m torchrl_decimsap.bench train

clean:
	rm -rf $(VENV) outputs multirun *.egg-info
