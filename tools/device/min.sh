# The shortest useful lent-GPU call (after stage.sh, with main.sh's carry); results in
# $OUT/results.tar (tools/device/results.sh), the most needed first (a call cut short keeps what it
# wrote): issue 16's profiles, issue 8's fingerprints and device tests, issue 18's first bake
# (shipped and compiled), bench, replay, animate, then issue 16's before/after profiles.
source tools/device/results.sh
source .device/warp-env.sh || exit 1
export PYTHONUNBUFFERED=1 KERR_AOT_DIR=$PWD/.device/aot90
# more.sh, on the same warm machine, reads these from /tmp (main.sh copies them too)
cp -r .device/aot90 /tmp/aot90; mkdir -p /tmp/farm; cp -r .device/farm/cpu_a /tmp/farm/cpu_a
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee $R/gpu.txt
python3 -c "
from kernels import aot; import warp as wp; wp.init()
s = aot.install('cuda:0', '.device/aot90'); print('shipped', len(s.shipped), 'to compile', s.to_compile, s.note)" 2>&1 | tail -3
P="timeout 30 python3 tools/profile_render.py --device cuda:0 --width 4096 --height 2048"
$P --out $R/profile_grid_new.json 2>&1 | tail -14
$P --method pixel --precision float64 --out $R/profile_pixel.json 2>&1 | tail -8
( time timeout 70 python3 tools/render_hashes.py --device cuda:0 --out $R/hashes_after.json ) 2>&1 | tail -4
( cd /tmp/before && WARP_CACHE_PATH=$PWD/cache timeout 70 python3 tools/render_hashes.py --device cuda:0 --out $R/hashes_before.json ) 2>&1 | tail -3
KERR_CPU_REFERENCE_DIR=.device/cpuref timeout 50 python3 -m pytest -q -p no:cacheprovider tests/kernels/test_device.py tests/kernels/test_grid.py -k "cpu_and_cuda or (readback and cuda) or (captured and cuda)" 2>&1 | tail -3
timeout 90 python3 tools/first_bake_bench.py --device cuda:0 --bundle .device/aot90 --out $R/first_bake_gpu.json 2>&1 | tail -24
( time timeout 80 python3 -m kernels bench --device cuda:0 --repeat 1 --out $R/bench.json ) 2>&1 | tail -24
timeout 60 python3 tools/replay_nav.py --device cuda:0 --width 1280 --height 720 --fps 60 --frames 600 --error-every 4 --out $R/replay_nav_gpu.json 2>&1 | tail -12
A="python3 -m kernels animate --device cuda:0 --precision float32 --method grid --width 4096 --height 2048 --from 50,0.45pi,0 --to 40,0.40pi,0.5 --frames 100"
( time timeout 40 $A --report $R/animate_nowrite.json ) 2>&1 | tail -4
$P --host-buffers 0 --readback --out $R/profile_grid_old.json 2>&1 | tail -14
$P --no-capture --out $R/profile_grid_nocapture.json 2>&1 | tail -2
