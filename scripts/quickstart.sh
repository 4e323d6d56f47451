#!/usr/bin/env bash
# The README quick start: the main job end to end on the embedded default.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-datasets/synth}
run() { cargo run --quiet --bin "$1" -- "${@:2}"; }
run ovexp-data generate --out "$OUT/maps" --houses 24 --episodes-per-scene 4 --seed 0
run ovexp-data verify "$OUT/maps"
run ovexp-data render "$OUT/maps" --episode 0 --png "$OUT/episode0.png"
run ovexp-data inspect "$OUT/maps/houses" --png "$OUT/top.png" | grep -E "^scene|categories  "
run ovexp-train fit train_configs/demo.toml --data "$OUT/maps" --out "$OUT/run" --overwrite
run ovexp-eval checkpoints "$OUT/run" --quick --out "$OUT/eval"
echo "quickstart: maps in $OUT/maps, renders in $OUT/, checkpoints and learning curves (curves.png) in $OUT/run/, evaluation (eval.png, episode renders) in $OUT/eval/"
