# A lent-GPU call after more.sh on the same warm machine (carry .device/warp-env.sh); results in
# $OUT/results.tar (tools/device/results.sh): issue 13's extremes matrix on the GPU. The matrix
# JSON is rewritten after each spin, so a call cut short keeps the spins it finished.
source tools/device/results.sh
source .device/warp-env.sh || exit 1
export PYTHONUNBUFFERED=1 KERR_AOT_DIR=/tmp/aot90
timeout 540 python3 tools/extremes.py --device cuda:0 --out $R/extremes_gpu.json --rule-out $R/precision_gpu.json 2>&1 | tail -8
