# First lent-GPU call: stages Warp part 1, the old engine and the farm plan in /tmp (tools/device/prepare.sh).
bash .device/warp-1/stage.sh
cp -r .device/before /tmp/before && mkdir -p /tmp/farm && cp -r .device/farm/plan /tmp/farm/plan && echo "staged the old code and the farm plan"
