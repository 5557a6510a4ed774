# Two entry points: `make demo` (the thesis scenario with the reference controllers) and
# `make test` (the whole test suite); `make docs` builds the documentation site into site/
# (strict: a broken link, a missing reference or any other warning fails). All create .venv
# on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# torch: the CPU build. On this machine `pip install torch==2.13.0` takes the CPU wheel from
# disk; elsewhere set TORCH_INDEX="--index-url https://download.pytorch.org/whl/cpu".
TORCH_VERSION ?= 2.13.0
# torchvision (BenchMARL needs it) must be the build of the same torch: installed beside it
TORCHVISION_VERSION ?= 0.28.0
TORCH_INDEX ?=
# every extra, so that CI runs the tests of the optional integrations (RLlib, TorchRL, peers)
EXTRAS ?= viz,render,rl,rllib,torchrl,bench,test,docs,benchmarl
DEMO_OUT ?= out/demo

.PHONY: setup demo test docs clean

$(VENV)/.installed: pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet "torch==$(TORCH_VERSION)" \
		"torchvision==$(TORCHVISION_VERSION)" $(TORCH_INDEX)
	$(BIN)/python -m pip install --quiet -e ".[$(EXTRAS)]"
	# compile the step kernel into numba's cache now: a program's first reset then loads it
	$(BIN)/fleet-env warmup
	touch $@

setup: $(VENV)/.installed

demo: setup
	$(BIN)/fleet-env demo --out $(DEMO_OUT)

test: setup
	$(BIN)/python -m pytest -q

# NO_MKDOCS_2_WARNING: silences Material's banner about a future MkDocs 2 (the extra pins 1.x)
docs: setup
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) out site
