#!/bin/sh
# The perception error model's two studies (docs/results/perception-model.md): for each pair of
# sweeps, the training runs with the rendered camera, the model fitted from them, the held-out
# runs flown with the rendered camera, the error model and the geometric camera, and the two
# comparisons. About an hour and a half on two cores.
#
#     sh studies/perception-model/run.sh [OUT]      (default reports/studies/perception-model)
set -eu
here=$(dirname "$0")
out=${1:-reports/studies/perception-model}
for pair in ":" "-lost:-lost"; do
    train="train${pair%%:*}"
    heldout="heldout${pair##*:}"
    harness batch "$here/$train.toml" --out "$out/$train" --set 'camera.model="rendered"'
    harness perception fit "$out/$train"
    harness batch "$here/$heldout.toml" --out "$out/$heldout-rendered" --set 'camera.model="rendered"'
    harness batch "$here/$heldout.toml" --out "$out/$heldout-model" --set 'camera.model="error-model"' \
        --set "camera.error_model=\"$out/$train/perception-model.json\""
    harness batch "$here/$heldout.toml" --out "$out/$heldout-geometric" --set 'camera.model="geometric"'
    # exit 1 is a finding (MISMATCH), not a failure of the study
    harness perception compare "$out/$heldout-rendered" "$out/$heldout-model" || [ $? -eq 1 ]
    harness perception compare "$out/$heldout-rendered" "$out/$heldout-geometric" || [ $? -eq 1 ]
done
