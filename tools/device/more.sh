# A lent-GPU call (tools/device/prepare.sh says what to carry); results in $OUT/results.tar
# (tools/device/results.sh).
source tools/device/results.sh
source .device/warp-env.sh || exit 1
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --target /tmp/site .whl/*.whl
export PYTHONPATH=/tmp/site:$PYTHONPATH PYTHONUNBUFFERED=1 KERR_AOT_DIR=/tmp/aot90
timeout 240 python3 tools/bench_paths.py --device cuda:0 --width 4096 --height 2048 --frames 200 --spacings 1,2,4,5,10,20,40 --parts spacing --out $R/paths_a.json 2>&1 | tail -12
A="python3 -m kernels animate --device cuda:0 --precision float32 --method grid --width 4096 --height 2048 --from 50,0.45pi,0 --to 40,0.40pi,0.5 --frames 100"
( time timeout 90 $A --out /tmp/anim/f_###.exr --report $R/animate_write.json ) 2>&1 | tail -4
timeout 60 python3 tools/farm_devices.py --devices cuda:0 --retrace --plan /tmp/farm/plan --reference /tmp/farm/cpu_a --keep /tmp/farmkeep --out $R/farm_devices_gpu.json 2>&1 | tail -8
timeout 60 python3 tools/first_bake_bench.py --device cuda:0 --bundle /tmp/aot90 --no-jit --out $R/first_bake_gpu.json 2>&1 | tail -8
timeout 80 python3 tools/stereo_bench.py --device cuda:0 --size 4096x2048 --out $R/stereo_gpu.json 2>&1 | tail -8
