#!/bin/bash
# How the checkpoints were re-made on dataset version 3 (issue 27) on the 2-core CPU machine:
# data, the physics fits, the physics model's std constants, hybrid and anp side by side, then
# the choice on the validation configurations and Table 3. Results: docs/model.md.
set -euo pipefail
source .venv/bin/activate
# 1. Data (format 3): the 57 train shapes x 3 configurations; the 12 test shapes x 6 for Table 3.
pushbot dataset generate --out data/simpush_test --shapes test --configs 6 --workers 2
pushbot dataset generate --out data/simpush_train --shapes train --configs 3 --workers 2
# 2. anp from the shipped anp's weights (one thread), while the physics fits hybrid trains on
#    are made: 40 tuples of every training shard.
OMP_NUM_THREADS=1 pushbot train --data data/simpush_train --model anp --out runs/train/anp_v3.pt \
  --init-from pushbot/checkpoints/anp.pt --lr 5e-4 --epochs 30 --tuples-per-config 40 \
  --max-minutes 30 &
pushbot dataset physics --data data/simpush_train --tuples 40 --workers 2
# 3. The physics model's std constants, on the train split only (pasted into
#    pushbot/model/physics.py CALIBRATION).
python scripts/calibrate_physics_std.py data/simpush_train
# 4. hybrid from the shipped anp's weights, one thread. The epoch with the best validation loss
#    is kept (runs/train/*.best.pt).
OMP_NUM_THREADS=1 pushbot train --data data/simpush_train --model hybrid \
  --out runs/train/hybrid_v3.pt --init-from pushbot/checkpoints/anp.pt --lr 5e-4 --epochs 30 \
  --tuples-per-config 40 --max-minutes 30
wait
python -c "from pushbot.model.checkpoint import export_checkpoint as e; \
e('runs/train/hybrid_v3.best.pt', 'runs/train/hybrid_v3_ship.pt'); \
e('runs/train/anp_v3.best.pt', 'runs/train/anp_v3_ship.pt')"
# 5. The choice, on the validation configurations (never the test shapes), then Table 3.
pushbot evaluate prediction --data data/simpush_train --split train --part validation \
  --checkpoints pushbot/checkpoints/anp.pt pushbot/checkpoints/hybrid.pt \
  runs/train/anp_v3_ship.pt runs/train/hybrid_v3_ship.pt --models physics,knn,prior_mean \
  --tuples-per-config 10 --json benchmarks/prediction-validation.json \
  --markdown docs/prediction-validation-table.md
pushbot evaluate prediction --data data/simpush_test --split test \
  --checkpoints pushbot/checkpoints/anp.pt pushbot/checkpoints/hybrid.pt \
  runs/train/anp_v3_ship.pt runs/train/hybrid_v3_ship.pt --models physics,knn,prior_mean \
  --tuples-per-config 10 --json benchmarks/prediction.json --markdown docs/prediction-table.md
