#!/usr/bin/env bash
# Train the default CNet, RNet and ANet on a shard folder with the shipped configs, then evaluate them on
# the test sequences: the run scripts/ship_weights.py copies into grip/models/weights/.
#
#   bash scripts/train_default_weights.sh SHARDS OUT TEST_SYNTH_DIR
#
# SHARDS: a shard folder (or a folder of shard folders) from `grip sensors`, with train and validation
# sequences; OUT: runs go to OUT/cnet, OUT/rnet, OUT/anet and the evaluation to OUT/eval; TEST_SYNTH_DIR: a
# `grip synth` output whose sequences/test/*.h5 and meshes/ are evaluated. Each stage resumes a stopped run
# (checkpoints resume exactly) and a finished stage is skipped, so the script can be killed and rerun.
set -euo pipefail
shards=${1:?shard folder}
out=${2:?output folder}
test_dir=${3:?synth folder with the test sequences}
here=$(cd "$(dirname "$0")/.." && pwd)
grip="$here/.venv/bin/grip"
mkdir -p "$out"

stage() {  # stage NAME COMMAND...: run unless OUT/NAME.done exists; time it into OUT/NAME.seconds
    local name=$1
    shift
    if [[ -f "$out/$name.done" ]]; then
        echo "$name: done before, skipped"
        return
    fi
    local start=$SECONDS
    "$@" > "$out/$name.log" 2>&1
    echo $((SECONDS - start)) > "$out/$name.seconds"
    touch "$out/$name.done"
    echo "$name: $((SECONDS - start)) s"
}

resume() {  # --resume when a run folder already holds a training state
    [[ -f "$1/train_state.safetensors" ]] && echo --resume || true
}

stage cnet "$grip" train cnet --shards "$shards" --out "$out/cnet" --config "$here/config/train/cnet.yaml" \
    --no-progress $(resume "$out/cnet")
stage rnet "$grip" train rnet --shards "$shards" --out "$out/rnet" --config "$here/config/train/rnet.yaml" \
    --cnet "$out/cnet/model.safetensors" --no-progress $(resume "$out/rnet")
stage anet "$grip" train anet --shards "$shards" --out "$out/anet" --config "$here/config/train/anet.yaml" \
    --no-progress $(resume "$out/anet")
stage eval "$grip" evaluate --sequences "$test_dir"/sequences/test/*.h5 --mesh-dir "$test_dir/meshes" \
    --cnet "$out/cnet/model.safetensors" --rnet "$out/rnet/model.safetensors" \
    --anet "$out/anet/model.safetensors" --train-shards "$shards" --train-split train --every 3 --max-frames 12 \
    --out "$out/eval"
