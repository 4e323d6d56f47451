"""Learning curves of runs side by side: validation loss, and validation AP as a multiple of
chance AP (1 = nothing learnt), per step.

    python scripts/plot_curves.py --out curves.png ovexp=RUN_A/metrics.jsonl torch=RUN_B/metrics.jsonl

Each argument is LABEL=metrics.jsonl, written by `ovexp-train fit` or scripts/torch_train.py
(same keys). Needs matplotlib.
"""
import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="+", help="LABEL=path/to/metrics.jsonl")
    ap.add_argument("--out", required=True)
    ap.add_argument("--title", default="")
    a = ap.parse_args()
    fig, (ax_l, ax_ap) = plt.subplots(1, 2, figsize=(10, 3.8))
    for spec in a.runs:
        label, path = spec.split("=", 1)
        rows = [json.loads(line) for line in open(path) if line.strip()]
        steps = [r["step"] for r in rows]
        (line,) = ax_l.plot(steps, [r.get("val_loss") for r in rows], marker="o", label=f"{label} validation")
        ratio = [r["val_ap"] / r["val_chance_ap"] if r.get("val_ap") and r.get("val_chance_ap") else None for r in rows]
        ax_ap.plot(steps, ratio, marker="o", color=line.get_color(), label=label)
    ax_ap.axhline(1.0, ls="--", color="grey", label="chance")
    ax_l.set_xlabel("step")
    ax_l.set_ylabel("validation BCE")
    ax_l.legend(fontsize=8)
    ax_ap.set_xlabel("step")
    ax_ap.set_ylabel("validation AP / chance AP")
    ax_ap.set_ylim(bottom=0)
    ax_ap.legend(fontsize=8)
    if a.title:
        fig.suptitle(a.title)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)


if __name__ == "__main__":
    main()
