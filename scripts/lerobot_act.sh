#!/usr/bin/env bash
# LeRobot's own ACT beside our policies (docs/results.md, "LeRobot ACT beside it"): export the `make demo`
# dataset, train ACT with LeRobot's trainer in its own venv on the CPU, wrap it in a checkpoint of ours, and
# score it with `dobbe eval` on the same cells.
#
#   bash scripts/lerobot_act.sh [OUT]        (OUT default runs/lerobot_act; STEPS=300 EPISODES=20 CELLS=...)
#
# Needs runs/demo/dataset (`make demo`) and .venv-lerobot with lerobot==0.4.4 (`make test-lerobot` installs it,
# or $LEROBOT_VENV). Offline: no hub access, no ImageNet backbone weights. Every step runs under nice with one
# thread, for a shared machine; each resumes where it stopped (drop its output to redo it).
set -euo pipefail
cd "$(dirname "$0")/.."

OUT=${1:-runs/lerobot_act}
DATASET=${DATASET:-runs/demo/dataset}
STEPS=${STEPS:-300}
EPISODES=${EPISODES:-20}
CELLS=${CELLS:-nominal,another_day}
STRIDE=8  # our data.k: one action spans 8 frames at 30 fps, one robot step
LEROBOT_PY=${LEROBOT_VENV:-.venv-lerobot}/bin/python
REPO_ID=dobbe/drawer_open
RUN="nice -n 19 env OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 HF_HUB_OFFLINE=1 HF_DATASETS_OFFLINE=1 HF_HOME=$OUT/hf"
mkdir -p "$OUT"

EXPORT=$OUT/data/$REPO_ID
if [ ! -f "$EXPORT/meta/info.json" ]; then
  $RUN .venv/bin/stick-data export-lerobot "$DATASET" --out "$OUT/data" --repo-id "$REPO_ID" --action-steps $STRIDE --quiet
fi
# The training episodes only (the export lists the validation ones after them, meta/info.json "splits").
EPISODES_LIST=$(.venv/bin/python -c "import json,sys; a,b=json.load(open(sys.argv[1]))['splits']['train'].split(':'); print(list(range(int(a),int(b))))" "$EXPORT/meta/info.json" | tr -d ' ')

PRETRAINED=$OUT/train/checkpoints/last/pretrained_model
if [ ! -f "$PRETRAINED/model.safetensors" ]; then
  rm -rf "$OUT/train" "$OUT/losses.jsonl"
  start=$(date +%s)
  $RUN "$LEROBOT_PY" policy/policies/lerobot_act/train_lerobot.py --stride $STRIDE \
    --inputs observation.images.wrist --losses "$OUT/losses.jsonl" -- \
    --dataset.repo_id=$REPO_ID --dataset.root="$EXPORT" --dataset.video_backend=pyav "--dataset.episodes=$EPISODES_LIST" \
    --policy.type=act --policy.device=cpu --policy.use_amp=false --policy.push_to_hub=false \
    --policy.pretrained_backbone_weights=null --policy.chunk_size=10 --policy.n_action_steps=1 \
    --policy.temporal_ensemble_coeff=0.01 --policy.optimizer_lr=1e-4 --policy.optimizer_lr_backbone=1e-4 \
    --batch_size=8 --steps="$STEPS" --log_freq=25 --save_freq="$STEPS" --num_workers=0 --eval_freq=0 --seed=0 \
    --output_dir="$OUT/train" --job_name=act_drawer_open --wandb.enable=false 2> "$OUT/train.log"
  echo "training: $(( $(date +%s) - start )) s" | tee -a "$OUT/train.log"
fi

CKPT=$OUT/act.pt
.venv/bin/python -m policy.policies.lerobot_act.make_checkpoint --pretrained "$PRETRAINED" --dataset "$DATASET" \
  --export "$EXPORT" --stride $STRIDE --losses "$OUT/losses.jsonl" --out "$CKPT"

# `dobbe eval` with the kind registered first (until policy/policies/__init__.py imports it); one worker, ACT's
# own process answering one step at a time, its memory reset by the robot loop at each episode's start.
$RUN .venv/bin/python -c "import sys, policy.policies.lerobot_act; from dobbe.cli import main; sys.exit(main())" \
  eval "$CKPT" --task drawer_open --conditions "$CELLS" --episodes "$EPISODES" --workers 1 --backend torch \
  --out "$OUT/eval" | tee "$OUT/eval.txt"

# Per-step latency of the policy alone (a 640x480 frame in, the action out): the pipe round trip and ACT's own
# compute in the LeRobot process, one thread each, over 40 steps of one episode.
$RUN .venv/bin/python -c "
import json, sys, time
import numpy as np, torch
import policy, policy.policies.lerobot_act
from policy.preprocess import preprocess_rgb
torch.set_num_threads(1)
p = policy.load(sys.argv[1])
actor = p.kind.actor(p.model)
frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
wall = []
for _ in range(40):
    t0 = time.perf_counter()
    actor.step(preprocess_rgb(frame, p.preprocess), None)
    wall.append(1000 * (time.perf_counter() - t0))
child = p.model.steps_ms[-40:]
print(json.dumps({'act_ms_median': round(float(np.median(wall)), 1), 'act_ms_p90': round(float(np.percentile(wall, 90)), 1),
                  'lerobot_ms_median': round(float(np.median(child)), 1)}))
" "$CKPT" | tee "$OUT/latency.json"

# Open loop on the validation demonstrations: ACT's first chunk row against the labels, normalized with our
# make-demo checkpoint's statistics (comparable with its val_loss).
STATS=$(.venv/bin/python -c "import json; from policy import checkpoint; print(json.dumps(checkpoint.read('runs/demo/policy/best.pt')['stats']))")
VAL=$(.venv/bin/python -c "import json,sys; a,b=json.load(open(sys.argv[1]))['splits']['val'].split(':'); print(*range(int(a),int(b)))" "$EXPORT/meta/info.json")
# shellcheck disable=SC2086
$RUN "$LEROBOT_PY" policy/policies/lerobot_act/val_lerobot.py "$PRETRAINED" "$EXPORT" --episodes $VAL --stats "$STATS" \
  --action-steps $STRIDE 2> "$OUT/val.err" | tee "$OUT/val.json"
