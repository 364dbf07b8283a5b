#!/bin/bash
# How the default checkpoint (pushbot/checkpoints/hybrid.pt) was made on the 2-core CPU machine,
# with the anp trained beside it at the same budget. Results: docs/model.md, docs/physics.md.
set -euo pipefail
source .venv/bin/activate
# 1. Data (format 2): the 57 train shapes x 3 configurations; the 12 test shapes x 6 for Table 3.
pushbot dataset generate --out data/simpush_train --shapes train --configs 3 --workers 2
pushbot dataset generate --out data/simpush_test --shapes test --configs 6 --workers 2
# 2. The physics fits hybrid trains on: 40 tuples of every training shard.
pushbot dataset physics --data data/simpush_train --tuples 40 --workers 2
# 3. The physics model's std constants, on the train split only.
python scripts/calibrate_physics_std.py data/simpush_train
# 4. hybrid and anp, both from the shipped anp's weights, one thread each, side by side; stopped
#    after 39 min (anp, 20 epochs) and 31 min (hybrid, 16 epochs). The epoch with the best
#    validation loss was kept (runs/train/*.best.pt, copied when the curve reached a new low).
OMP_NUM_THREADS=1 pushbot train --data data/simpush_train --model anp --out runs/train/anp_ft.pt \
  --init-from pushbot/checkpoints/anp.pt --lr 5e-4 --epochs 30 --tuples-per-config 40 \
  --max-minutes 50 &
OMP_NUM_THREADS=1 pushbot train --data data/simpush_train --model hybrid \
  --out runs/train/hybrid.pt --init-from pushbot/checkpoints/anp.pt --lr 5e-4 --epochs 30 \
  --tuples-per-config 40 --max-minutes 50
wait
python -c "from pushbot.model.checkpoint import export_checkpoint as e; \
e('runs/train/hybrid.best.pt', 'runs/train/hybrid_ship.pt'); \
e('runs/train/anp_ft.best.pt', 'runs/train/anp_ft_ship.pt')"
# 5. The choice, on the validation configurations (never the test shapes), then Table 3.
for part in "--data data/simpush_train --split train --part validation" \
            "--data data/simpush_test --split test"; do
  # shellcheck disable=SC2086
  pushbot evaluate prediction $part --checkpoints pushbot/checkpoints/anp.pt \
    runs/train/anp_ft_ship.pt runs/train/hybrid_ship.pt --models physics,knn,prior_mean \
    --tuples-per-config 10
done
cp runs/train/hybrid_ship.pt pushbot/checkpoints/hybrid.pt
