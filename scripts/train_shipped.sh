#!/bin/bash
# How the shipped checkpoint (pushbot/checkpoints/anp.pt) was made, on the 2-core CPU machine.
# Timings and results: docs/model.md. Run from the repository root after scripts/setup.sh.
set -euo pipefail
source .venv/bin/activate
# 1. Data: all 69 shapes x 8 configurations (seed 0), plus more training configurations drawn
#    with seeds 1 and 2 (the test shapes stay those of seed 0).
pushbot dataset generate --out data/simpush --shapes all --configs 8 --workers 2
pushbot dataset generate --out data/simpush-s1 --shapes train --configs 8 --seed 1 --workers 2
pushbot dataset generate --out data/simpush-s2 --shapes train --configs 4 --seed 2 --workers 2
# 2. The same-budget comparison: every model 2 epochs on data/simpush (one thread each).
for m in anp feature no_action_maps no_residual_attention naive_cnn pushnet; do
  OMP_NUM_THREADS=1 pushbot train --data data/simpush --model "$m" --epochs 2 --out "runs/budget/$m.pt"
done
# 3. The shipped model: anp continued from its budget checkpoint on all three datasets.
cp runs/budget/anp.pt runs/anp.pt
pushbot train --data data/simpush data/simpush-s1 data/simpush-s2 --model anp --resume \
  --epochs "${EPOCHS:-12}" --max-minutes "${MINUTES:-55}" --out runs/anp.pt
python -c "from pushbot.checkpoint import export_checkpoint as e; e('runs/anp.pt', 'pushbot/checkpoints/anp.pt')"
# 4. Table 3 on the held-out test shapes, and the speed of one affordance map.
pushbot evaluate prediction --data data/simpush --split test \
  --checkpoints pushbot/checkpoints/anp.pt runs/budget/*.pt --models knn,prior_mean \
  --json benchmarks/prediction.json --markdown docs/prediction-table.md
pushbot bench affordance --json > benchmarks/affordance.json
