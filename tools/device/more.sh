# A lent-GPU call after min.sh on the same warm machine (carry .device/warp-env.sh); results in
# $OUT/results.tar (tools/device/results.sh): issue 10's error-bounded paths and summary sweep,
# issue 13's trade-off sweep and extremes matrix on the GPU.
source tools/device/results.sh
source .device/warp-env.sh || exit 1
export PYTHONUNBUFFERED=1 KERR_AOT_DIR=/tmp/aot90
timeout 200 python3 tools/bench_paths.py --device cuda:0 --width 4096 --height 2048 --path-frames 41 --parts paths,sweep --out $R/paths_b.json 2>&1 | tail -14
timeout 330 python3 -m kernels tradeoff --device cuda:0 --width 2048 --out $R/tradeoff_gpu.json 2>&1 | tail -12
