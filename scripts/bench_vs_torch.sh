#!/usr/bin/env bash
# ovexp's CPU training step against the PyTorch reference, in one sitting, interleaved: for each
# (crop, C) the ovexp kernel path (`cargo bench --profile dev --bench train -- --one …`, with its
# per-phase profile) and then ../shared/bench/torch_ref.py --fold (2 threads, oneDNN off, relu,
# 93 classes). Prints the JSON lines of both; needs a Python with torch (TORCH_PY, default python3)
# and the quick start's maps (OVEXP_BENCH_DATA, default datasets/synth/maps).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${TORCH_PY:-python3}
REF=${TORCH_REF:-../shared/bench/torch_ref.py}
export OVEXP_BENCH_DATA=${OVEXP_BENCH_DATA:-datasets/synth/maps}
cargo bench --profile dev --bench train --no-run 2> /dev/null
"$PY" -c "import torch; print('torch', torch.__version__)"
for crop in 240 720; do
  for c in 384 512; do
    cargo bench --profile dev --bench train -- --one "$crop" "$c" kernel flex 2> /dev/null | grep '^{'
    "$PY" "$REF" --M "$crop" --B 8 --C "$c" --fold --N 93 --act relu --threads 2 2> /dev/null | grep '^RESULT' | sed 's/^RESULT /{"name":"torch.step","crop":'"$crop"',"C":'"$c"',"result":/; s/$/}/'
  done
done
