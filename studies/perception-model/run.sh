#!/bin/sh
# The perception error model's two studies (docs/results/perception-model.md): for each pair of
# sweeps, the training runs with the rendered camera, the model fitted from them, the held-out
# runs flown with the rendered camera, the error model and the geometric camera, and the two
# comparisons. About an hour and a half on two cores.
#
#     sh studies/perception-model/run.sh [OUT]      (default reports/studies/perception-model)
#
# SAMPLES=N flies N samples of each sweep instead of its own number: a smoke test of the script,
# not the study (the comparisons need the sweeps' own sizes).
set -eu
here=$(dirname "$0")
out=${1:-reports/studies/perception-model}
samples=${SAMPLES:+--samples $SAMPLES}
# a campaign: resumed where a folder holds runs; exit 1 (some runs failed a requirement) is a
# finding the comparison reads, not a failure of the study
batch() {
    folder=$1; shift
    resume=$([ -d "$folder/runs" ] && echo --resume || true)
    harness batch "$@" --out "$folder" $samples $resume || [ $? -eq 1 ]
}
for pair in ":" "-lost:-lost"; do
    train="train${pair%%:*}"
    heldout="heldout${pair##*:}"
    batch "$out/$train" "$here/$train.toml" --set 'camera.model="rendered"'
    harness perception fit "$out/$train"
    batch "$out/$heldout-rendered" "$here/$heldout.toml" --set 'camera.model="rendered"'
    batch "$out/$heldout-model" "$here/$heldout.toml" --set 'camera.model="error-model"' \
        --set "camera.error_model=\"$out/$train/perception-model.json\""
    batch "$out/$heldout-geometric" "$here/$heldout.toml" --set 'camera.model="geometric"'
    harness perception compare "$out/$heldout-rendered" "$out/$heldout-model" || [ $? -eq 1 ]
    harness perception compare "$out/$heldout-rendered" "$out/$heldout-geometric" || [ $? -eq 1 ]
done
