#!/usr/bin/env bash
# Prepares, on this machine (no GPU needed), everything a lent-GPU session carries, so that the GPU
# machine compiles nothing (docs/BENCHMARKS.md, "Next GPU session"):
#   .device/warp-1, .device/warp-2, .device/warp-env.sh   Warp for the GPU machine
#   .device/aot90        sm_90 CUBIN of every engine module (NVRTC here), kept current by `aot update`
#   .device/cpuref       CPU renders for the device-agreement test
#   .device/before       the engine at BEFORE (default f3c9b12, before the restructuring) with its
#                        sm_90 CUBIN, for bitwise CUDA fingerprints of before and after on one GPU
#   .device/farm         a stored-grid plan, its grids and its CPU frames (farm_devices --reference)
# Then: tools/device/stage.sh (carry .device/warp-1 .device/before .device/farm/plan tools/device),
# within 30 s tools/device/main.sh (carry .device/warp-2 .device/warp-env.sh .device/aot90
# .device/cpuref .device/farm/cpu_a), then tools/device/more.sh (carry .device/warp-env.sh).
# tools/device/min.sh is the shortest useful session (after stage.sh; about 7 minutes).
set -euo pipefail
root=$(git rev-parse --show-toplevel)
cd "$root"
py=${PY:-.venv/bin/python}
before=${BEFORE:-f3c9b12}
bash ../shared/tools/warp-for-device.sh
if [ -f .device/aot90/manifest.json ]; then
  "$py" -m kernels.aot update .device/aot90
else
  "$py" -m kernels.aot build --no-cpu --cuda-arch 90 --ptx-arch --out .device/aot90
fi
rm -rf .device/cpuref && PYTHONPATH=. "$py" tests/kernels/test_device.py .device/cpuref
if [ ! -d .device/before/cache ]; then
  tmp=$(mktemp -d) && git worktree add -f "$tmp/before" "$before" >/dev/null
  mkdir -p .device/before/tools && cp -r "$tmp/before/kernels" .device/before/
  git worktree remove --force "$tmp/before"
  # render_hashes of today, made to run on the old engine: no kernel bundle to install, CUBIN as compiled here
  sed -e 's/^from kernels.cli import install_shipped_kernels.*$/install_shipped_kernels = lambda device: None/' \
      -e 's/^import numpy as np  # noqa: E402/import numpy as np  # noqa: E402\nimport warp as _wp  # noqa: E402\n_wp.config.cuda_output = "cubin"/' \
      tools/render_hashes.py > .device/before/tools/render_hashes.py
  WARP_CACHE_PATH="$root/.device/before/cache" "$py" tools/device/compile_commit.py "$root/.device/before" --workers 2
  find .device/before/cache -name "*.cu" -delete
fi
if [ ! -d .device/farm/cpu_a ]; then
  rm -rf .device/farm && "$py" tools/farm_devices.py --devices cpu --width 512 --height 256 --keep .device/farm --out .device/farm_cpu.json
fi
du -sh .device/* | sort -h
