# The shortest useful lent-GPU call (after stage.sh, with main.sh's carry); results in
# $OUT/results.tar (tools/device/results.sh), the most needed first (a call cut short keeps what it
# wrote). What session 13's H200 run left open: issue 8/16's CUDA build modes (the two trace
# kernels compared ray by ray, the three build tests that failed, the fingerprints against session
# 13's, the size of the grid's differences from the engine before the restructuring), issue 12's stereo cost, issue 10's Table A.1 at
# 4096x2048 (errors now on the device).
source tools/device/results.sh
source .device/warp-env.sh || exit 1
export PYTHONUNBUFFERED=1 KERR_AOT_DIR=$PWD/.device/aot90
# more.sh, on the same warm machine, reads these from /tmp (main.sh copies them too)
cp -r .device/aot90 /tmp/aot90; mkdir -p /tmp/farm; cp -r .device/farm/cpu_a /tmp/farm/cpu_a
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee $R/gpu.txt
python3 -c "
from kernels import aot; import warp as wp; wp.init()
s = aot.install('cuda:0', '.device/aot90'); print('shipped', len(s.shipped), 'to compile', s.to_compile, s.note)" 2>&1 | tail -3
timeout 40 python3 tools/device/diag13.py cuda:0 2>&1 | tee $R/diag13.txt | tail -16
KERR_CPU_REFERENCE_DIR=.device/cpuref timeout 50 python3 -m pytest -q -p no:cacheprovider tests/kernels/test_device.py tests/kernels/test_grid.py -k "cpu_and_cuda or (readback and cuda) or (captured and cuda)" 2>&1 | tail -3
( time timeout 70 python3 tools/render_hashes.py --device cuda:0 --out $R/hashes_after.json --compare docs/bench/2026-12-17_h200_hashes_after_1d14dc0.json ) 2>&1 | tail -6
# issue 8: how large the CUDA grid's differences from the engine before the restructuring are (the hashes say only that they differ)
ROOT=$PWD; ( cd /tmp/before && WARP_CACHE_PATH=$PWD/cache timeout 60 python3 $ROOT/tools/device/render_dump.py --root /tmp/before --cubin --device cuda:0 --out /tmp/dump_before.npz ) 2>&1 | tail -2
timeout 40 python3 tools/device/render_dump.py --device cuda:0 --out /tmp/dump_after.npz 2>&1 | tail -2
python3 tools/device/render_diff.py /tmp/dump_before.npz /tmp/dump_after.npz --json $R/render_diff.json 2>&1 | tee $R/render_diff.txt | tail -30
timeout 100 python3 tools/stereo_bench.py --device cuda:0 --size 4096x2048 --timings-only --out $R/stereo_gpu.json 2>&1 | tail -4
timeout 240 python3 tools/bench_paths.py --device cuda:0 --width 4096 --height 2048 --frames 200 --spacings 1,2,4,5,10,20,40 --parts spacing --out $R/paths_a.json 2>&1 | tail -14
