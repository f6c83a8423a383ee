# Set-up, demo and tests. `make demo` builds the environment and renders the default scene;
# `make test` runs the test suite (CI runs it through .ci/run).
SHELL := /bin/bash
VENV ?= .venv
PY := $(VENV)/bin/python
# Python 3.13 (bpy 5.3 needs it): on PATH, else pyenv's newest 3.13.
PYTHON313 ?= $(shell command -v python3.13 >/dev/null 2>&1 && python3.13 -c 'import sys; assert sys.version_info[:2]==(3,13)' 2>/dev/null && command -v python3.13 || \
	ls -d "$$(pyenv root 2>/dev/null || echo $$HOME/.pyenv)"/versions/3.13*/bin/python3.13 2>/dev/null | sort -V | tail -n 1)

.PHONY: venv demo render test bench extension clean

$(VENV)/.ready: requirements-dev.txt
	@test -n "$(PYTHON313)" || { echo "error: Python 3.13 not found (install it, or set PYTHON313=/path/to/python3.13)"; exit 2; }
	"$(PYTHON313)" -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements-dev.txt
	touch $@

venv: $(VENV)/.ready

# The main job: headless Blender scene with a black hole, baked sky, one Cycles frame
# -> out/demo.blend, out/demo.png (bake in out/kerr_bake/).
demo: venv
	$(PY) -m kerr_addon.demo --out out --width 960 --samples 16

# The engine alone: thesis scene as EXR (beauty + AOVs) and PNG preview.
render: venv
	$(PY) -m kernels render --preset thesis --width 2048 --height 1024 --aov all --preview --out out/thesis.exr

test: venv
	$(PY) -m pytest -q

# The renderer benchmark (bench/pixel.py: per pixel, then the adaptive grid) -> out/bench.json;
# the other measurements: python -m bench.<name> (bench/__init__.py), figures in docs/BENCHMARKS.md.
bench: venv
	$(PY) -m bench --out out/bench.json

# Installable zips per platform (warp-lang wheels fetched at build time) in dist/, with the kernels
# compiled ahead of time (CPU code for this platform, CUDA CUBIN sm_75..sm_90 + PTX: NVRTC, no GPU
# needed, but the CUDA part takes long on few cores). EXTENSION_FLAGS=--no-cuda: CPU code only;
# EXTENSION_FLAGS="--cuda-bundle DIR": CUDA code built elsewhere (python -m kernels.aot build --no-cpu).
EXTENSION_FLAGS ?=
extension: venv
	$(PY) tools/build_extension.py $(EXTENSION_FLAGS)

clean:
	rm -rf out dist

# Mutation testing, on demand (not part of `make test`/CI): curated small bugs in kernels/ applied
# one at a time to a temporary copy, each against a targeted test selection; writes
# docs/mutation.json and docs/MUTATION.md. `$(PY) tools/mutate.py --check` only re-anchors.
.PHONY: mutate
mutate: venv
	$(PY) tools/mutate.py

# Fault-and-soak suite at full size, on demand (docs/RELIABILITY.md; CI runs the small one in tests/soak):
# 1000-frame soak, 10 SIGKILLs of a 200-frame bake, full tmpfs (needs root), two writers, CUDA
# failure -> CPU. Writes docs/soak.json; figures in docs/RELIABILITY.md.
.PHONY: soak
soak: venv
	$(PY) -m bench.soak --size full --out docs/soak.json
