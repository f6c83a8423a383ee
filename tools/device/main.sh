# A lent-GPU call (tools/device/prepare.sh says what to carry); results in $OUT/results.tar
# (tools/device/results.sh). Ordered so that a run cut short still has what closes the most: issue 8
# (fingerprints before and after, device agreement, bench), then issue 16's profiles, animate, issue
# 15's replay.
source tools/device/results.sh
source .device/warp-env.sh || exit 1
export PYTHONUNBUFFERED=1 KERR_AOT_DIR=$PWD/.device/aot90
cp -r .device/aot90 /tmp/aot90; cp -r .device/farm/cpu_a /tmp/farm/cpu_a
nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv | tee $R/gpu.txt
( time python3 -c "
from kernels import aot; import warp as wp; wp.init()
s = aot.install('cuda:0', '.device/aot90'); print('shipped', len(s.shipped), 'to compile', s.to_compile, s.note)" ) 2>&1 | tail -5
( time timeout 80 python3 tools/render_hashes.py --device cuda:0 --out $R/hashes_after.json ) 2>&1 | tail -4
( cd /tmp/before && WARP_CACHE_PATH=$PWD/cache timeout 80 python3 tools/render_hashes.py --device cuda:0 --out $R/hashes_before.json ) 2>&1 | tail -3
KERR_CPU_REFERENCE_DIR=.device/cpuref timeout 60 python3 -m pytest -q -p no:cacheprovider tests/kernels/test_device.py tests/kernels/test_session.py tests/kernels/test_grid.py -k "cpu_and_cuda or host_buffers or half_beauty_on_cuda or (readback and cuda) or (captured and cuda)" 2>&1 | tail -3
( time timeout 110 python3 -m kernels bench --device cuda:0 --repeat 2 --out $R/bench.json ) 2>&1 | tail -24
P="timeout 40 python3 tools/profile_render.py --device cuda:0 --width 4096 --height 2048"
$P --host-buffers 0 --readback --out $R/profile_grid_old.json 2>&1 | tail -16
$P --readback --out $R/profile_grid_pinned.json 2>&1 | tail -3
$P --no-capture --out $R/profile_grid_nocapture.json 2>&1 | tail -3
$P --out $R/profile_grid_new.json 2>&1 | tail -16
$P --method pixel --precision float64 --out $R/profile_pixel.json 2>&1 | tail -16
A="python3 -m kernels animate --device cuda:0 --precision float32 --method grid --width 4096 --height 2048 --from 50,0.45pi,0 --to 40,0.40pi,0.5 --frames 100"
( time timeout 50 $A --report $R/animate_nowrite.json ) 2>&1 | tail -4
( time timeout 60 $A --out /tmp/anim4/f_###.exr --report $R/animate_write.json ) 2>&1 | tail -4
( time timeout 60 $A --out /tmp/anim8/f_###.exr --writers 8 --report $R/animate_write8.json ) 2>&1 | tail -4
timeout 100 python3 tools/replay_nav.py --device cuda:0 --width 1280 --height 720 --fps 60 --frames 600 --out $R/replay_nav_gpu.json 2>&1 | tail -12
timeout 30 python3 tools/bench_host_copy.py --device cuda:0 --out $R/host_copy.json 2>&1 | tail -6
