"""Learning curves of runs side by side: validation loss and AP (with chance AP) per step.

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
        (line,) = ax_l.plot(steps, [r.get("val_loss") for r in rows], marker="o", label=f"{label} val")
        ax_l.plot(steps, [r.get("train_loss") for r in rows], ls=":", color=line.get_color(), label=f"{label} train")
        ax_ap.plot(steps, [r.get("val_ap") for r in rows], marker="o", color=line.get_color(), label=f"{label} AP")
        ax_ap.plot(steps, [r.get("val_chance_ap") for r in rows], ls="--", color=line.get_color(), alpha=0.6, label=f"{label} chance AP")
    base = [r.get("train_base_rate_loss") for r in rows]
    if any(b is not None for b in base):
        ax_l.plot(steps, base, ls="--", color="grey", label="base-rate loss")
    ax_l.set_xlabel("step")
    ax_l.set_ylabel("BCE")
    ax_l.set_yscale("log")
    ax_l.legend(fontsize=7)
    ax_ap.set_xlabel("step")
    ax_ap.set_ylabel("validation AP")
    ax_ap.legend(fontsize=7)
    if a.title:
        fig.suptitle(a.title)
    fig.tight_layout()
    fig.savefig(a.out, dpi=120)


if __name__ == "__main__":
    main()
