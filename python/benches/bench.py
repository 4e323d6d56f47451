"""Speed of the Python package, one JSON line per figure (the fields of `cargo bench`'s lines:
name, config, median, p90, min, max, unit, threads, backend).

    python python/benches/bench.py [--data DIR] [--quick]

- `python.dataset_sample`: `Dataset.sample(i)` over a dataset in order (samples/s; each
  episode's record is decoded once for its samples, as iteration reads them).
- `python.language_map`: `language_map(sample, table)` of a 960² sample, 384-d (ms).
- `python.predict_categorical_{240,720}`: `Predictor.predict(sample, "chair")` on a sparse 960²
  sample with the paper's architecture (384-d goals, P 16, D 512) at crop 240 (input stride 2,
  the CPU recipe) and 720 (the paper's) — the path `ovexp-eval` runs (ms per query);
  `…_240_dense_sample` the same from a dense sample (its categories scanned to COO first).
- `python.predict_dense_{240,720}`: the same queries on the dense (386, 960, 960) language map
  (explicit patch embedding; what a vision map takes) (ms per query).
- `python.vision_map_update`: `VisionMap.update` of one 160×120 frame (depth rendered in a
  procedural house) with 384-d features (ms).

Without `--data` it generates a small 960² dataset with `ovexp-data` (found as the tests find
it: OVEXP_BIN_DIR, $CARGO_TARGET_DIR/debug, target/debug). Checkpoints are seeded random
initialisations: speed does not depend on training.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import ovexp
import ovexp.testing

REPO = Path(__file__).resolve().parents[2]


def figure(name, config, seconds, unit, scale):
    v = sorted(s * scale for s in seconds)
    q = lambda p: v[min(len(v) - 1, int(p * (len(v) - 1) + 0.5))]
    print(json.dumps({"name": name, "config": config, "median": q(0.5), "p90": q(0.9), "min": v[0], "max": v[-1], "unit": unit, "threads": int(os.environ.get("RAYON_NUM_THREADS", os.cpu_count() or 1)), "backend": "flex (python)"}), flush=True)


def timed(f, repeats):
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return out


def bin_dir():
    for c in [os.environ.get("OVEXP_BIN_DIR"), os.environ.get("CARGO_TARGET_DIR") and str(Path(os.environ["CARGO_TARGET_DIR"]) / "debug"), str(REPO / "target" / "debug")]:
        if c and (Path(c) / "ovexp-data").exists():
            return Path(c)
    sys.exit("bench: ovexp-data not found; run `cargo build --bins` or pass --data DIR")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", help="a dataset folder (default: generate 2 houses × 1 episode, 960² maps)")
    ap.add_argument("--quick", action="store_true", help="fewer repeats, no 720² dense query")
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="ovexp-pybench-"))
    data = a.data
    if data is None:
        data = tmp / "maps"
        subprocess.run([str(bin_dir() / "ovexp-data"), "generate", "--houses", "2", "--episodes-per-scene", "1", "--steps", "300", "--out", str(data)], check=True, capture_output=True)
    ds = ovexp.Dataset(data)
    reps = 3 if a.quick else 10

    def read_all():
        for i in range(len(ds)):
            ds.sample(i)

    secs = timed(read_all, 2 if a.quick else 5)
    figure("python.dataset_sample", {"samples": len(ds), "map": ds.map_size}, [len(ds) / s for s in secs], "samples/s", 1.0)
    sample = ds.sample(len(ds) - 1)
    m = ds.map_size
    ck = {}
    for crop, stride in [(240, 2), (720, 1)]:
        ck[crop] = ovexp.testing.random_checkpoint(tmp / f"ck{crop}", model=dict(crop=crop, input_stride=stride), seed=1, categories=ds.categories)
    p = {c: ovexp.Predictor(path) for c, path in ck.items()}
    table = p[240].class_table()
    figure("python.language_map", {"map": m, "dim": 384}, timed(lambda: ovexp.language_map(sample, table), reps), "ms", 1e3)
    sparse = ds.sample(len(ds) - 1, sparse=True)
    for crop in [240, 720]:
        figure(f"python.predict_categorical_{crop}", {"map": m, "crop": crop, "input_stride": p[crop].input_stride, "window": p[crop].window, "sample": "sparse"}, timed(lambda: p[crop].predict(sparse, "chair"), reps), "ms", 1e3)
    figure("python.predict_categorical_240_dense_sample", {"map": m, "crop": 240, "input_stride": 2, "sample": "dense (N, M, M)"}, timed(lambda: p[240].predict(sample, "chair"), reps), "ms", 1e3)
    lm = ovexp.language_map(sample, table)
    for crop in [240] + ([] if a.quick else [720]):
        figure(f"python.predict_dense_{crop}", {"map": m, "crop": crop, "input_stride": p[crop].input_stride, "channels": lm.shape[0]}, timed(lambda: p[crop].predict(lm, "chair", center=sample["agent_cell"]), max(2, reps // 3)), "ms", 1e3)
    del lm
    rng = np.random.default_rng(0)
    sim = ovexp.testing.Simulator(ovexp.testing.synth_house(tmp / "house", seed=1))
    sim.reset(0)
    frame = sim.observe()
    vm = ovexp.VisionMap(m, 0.05, dim=384, center=frame["pose"][:2])
    feats = rng.standard_normal((120, 160, 384)).astype(np.float32)
    figure("python.vision_map_update", {"map": m, "frame": "160x120 (a rendered house frame)", "dim": 384, "points": int((frame["depth"] > 0).sum())},
           timed(lambda: vm.update(feats, frame["depth"], frame["pose"], feet=frame["feet"]), reps), "ms", 1e3)


if __name__ == "__main__":
    main()
