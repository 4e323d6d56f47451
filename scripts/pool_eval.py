#!/usr/bin/env python3
"""Pools closed-loop results of one policy over several `ovexp-eval checkpoints` runs (different
house sets) and prints its SPL against FBE's on the pooled paired episodes, with 95 % bootstrap
intervals over episodes (the same paired statistics as eval.json's rows).

    python scripts/pool_eval.py EVAL_DIR:POLICY [EVAL_DIR:POLICY ...] [--versus EVAL_DIR:POLICY ...]
                                [--samples 2000] [--seed 0]

POLICY is the `policy` of the episodes in EVAL_DIR/eval.json (`fbe`, `ground_truth`,
`cooccurrence`, `epoch-002`, `run/epoch-002`, ...). Every episode is paired with FBE's in the
same file, or with `--versus`: one EVAL_DIR:POLICY per run, in the same order, whose episodes
(the same scene, episode and split) are the baseline instead (two checkpoints scored by separate
commands on the same house set, whose episodes are identical). Standard library only.
"""
import argparse, json, random, sys


def episodes(spec):
    """SPL by (scene, episode, split) of one policy in one eval.json."""
    folder, _, policy = spec.rpartition(":")
    if not folder:
        sys.exit(f"{spec}: expected EVAL_DIR:POLICY")
    results = json.load(open(f"{folder}/eval.json"))["results"]
    mine = {(r["scene"], r["episode"], r["split"]): r["spl"] for r in results if r["policy"] == policy}
    if not mine:
        names = sorted({r["policy"] for r in results})
        sys.exit(f"{folder}/eval.json has no episodes of policy {policy!r}; it has {names}")
    return mine


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="EVAL_DIR:POLICY")
    ap.add_argument("--versus", nargs="+", help="EVAL_DIR:POLICY per run: the baseline instead of FBE")
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    if a.versus and len(a.versus) != len(a.runs):
        sys.exit(f"--versus gives {len(a.versus)} baselines for {len(a.runs)} runs: give one per run, in order")
    pairs = {}
    for i, spec in enumerate(a.runs):
        mine = episodes(spec)
        base = episodes(a.versus[i]) if a.versus else episodes(spec.rpartition(":")[0] + ":fbe")
        for k, spl in mine.items():
            if k in base:
                pairs.setdefault(k[2], []).append((spl, base[k]))
    against = "baseline" if a.versus else "FBE"
    rng = random.Random(a.seed)

    def stat(ps):
        m, f = sum(p[0] for p in ps) / len(ps), sum(p[1] for p in ps) / len(ps)
        return m - f, m / f if f > 0 else float("nan")

    for split, ps in sorted(pairs.items()):
        d, r = stat(ps)
        boot = [stat([ps[rng.randrange(len(ps))] for _ in ps]) for _ in range(a.samples)]
        lo, hi = int(0.025 * a.samples), int(0.975 * a.samples) - 1
        ds, rs = sorted(b[0] for b in boot), sorted(b[1] for b in boot)
        print(f"{split:7s} episodes {len(ps):4d}  SPL/{against} {r:.2f} [{rs[lo]:.2f}, {rs[hi]:.2f}]  ΔSPL {d:+.3f} [{ds[lo]:+.3f}, {ds[hi]:+.3f}]")


if __name__ == "__main__":
    main()
