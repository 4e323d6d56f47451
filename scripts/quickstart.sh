#!/usr/bin/env bash
# The README quick start: the main job end to end on the embedded default.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-datasets/synth}
run() { cargo run --quiet --bin "$1" -- "${@:2}"; }
run ovexp-data synth --count 8 --seed 0 --out "$OUT"
run ovexp-data inspect "$OUT" --png "$OUT/top.png" | grep -E "^scene|floors|categories  "
echo "quickstart: houses and top-down renders in $OUT/"
