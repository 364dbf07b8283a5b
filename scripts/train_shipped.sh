#!/bin/bash
# How the shipped checkpoint (pushbot/checkpoints/anp.pt) was made on the 2-core CPU machine.
# Timings, data sizes and results: docs/model.md. Run from the repository root after setup.sh.
set -euo pipefail
source .venv/bin/activate
# 1. Data: all 69 shapes x 8 configurations (seed 0: train and test shapes).
pushbot dataset generate --out data/simpush --shapes all --configs 8 --workers 2
# 2. The same-budget comparison: every model 2 epochs on that data, one thread each.
for m in anp feature no_action_maps no_residual_attention naive_cnn pushnet; do
  OMP_NUM_THREADS=1 pushbot train --data data/simpush --model "$m" --epochs 2 \
    --out "runs/budget/$m.pt"
done
# 3. More training configurations: seed 1 (8 per train shape) and seed 0's configurations 8-15
#    (the shipped run stopped this one after 274 of its 456 shards, for time; its manifest
#    lists the shards used). Test shapes are not touched.
pushbot dataset generate --out data/simpush-s1 --shapes train --configs 8 --seed 1 --workers 2
pushbot dataset generate --out data/simpush --shapes train --configs 16 --workers 2
# 4. The shipped model: anp continued from its 2-epoch checkpoint on the pooled data.
cp runs/budget/anp.pt runs/anp.pt
pushbot train --data data/simpush data/simpush-s1 --model anp --resume --epochs 14 \
  --max-minutes 45 --out runs/anp.pt
python -c "from pushbot.model.checkpoint import export_checkpoint as e; \
e('runs/anp.pt', 'pushbot/checkpoints/anp.pt')"
# 5. Table 3 on the held-out test shapes, and the speed of one push-affordance map.
pushbot evaluate prediction --data data/simpush --split test \
  --checkpoints pushbot/checkpoints/anp.pt runs/budget/*.pt --models knn,prior_mean \
  --json benchmarks/prediction.json --markdown docs/prediction-table.md
pushbot bench affordance --json > benchmarks/affordance.json
