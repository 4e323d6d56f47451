"""Independent PyTorch trainer for ovexp's goal predictor, on the samples ovexp trains on.

    ovexp-train export CONFIG.toml --out EXPORT [--steps N]
    python scripts/torch_train.py EXPORT --out RUN [--threads 2] [--eval-every N]

Reads an `ovexp-train export` folder (see src/train/export.rs for the layout), builds
tests/reference/ovexp_model.py's GoalPredictor with the export's model config (PyTorch's own
initialisation, not ovexp's), and trains it on the exported batches in their order with the
export's optimiser settings: AdamW (betas 0.9/0.999, eps 1e-8, weight decay), linear warm-up and
cosine decay over the schedule's total steps (ovexp's `learning_rate`), BCE with logits (mean over
cells, optional pos_weight), the output-bias prior and FiLM's γ bias when `model.output_prior` /
`model.film_gamma_bias` are set. Writes
`RUN/metrics.jsonl` with the same keys as ovexp's (`step`, `epoch`, `train_loss`, `val_loss`,
`val_ap`, `val_chance_ap`, `train_base_rate_loss`): AP over the cells unexplored at input time
(all cells for the `visible_*` copy tasks), samples with a target only — the same definition
as `ovexp-train fit`'s, so the two learning curves can be laid over each other
(scripts/plot_curves.py).

Needs: torch, numpy, safetensors (pip). Not run by CI.
"""
import argparse
import inspect
import json
import math
import os
import sys
import time

import torch
import torch.nn.functional as F
from safetensors.torch import load_file

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "reference"))
from ovexp_model import GoalPredictor  # noqa: E402


def densify(b, k, c):
    """Class weights [n, K + 2, c, c]: planes, then the COO entries of the K classes."""
    n = b["planes"].shape[0]
    s = torch.zeros(n, k + 2, c * c)
    s[:, :2] = b["planes"].reshape(n, 2, c * c)
    off = b["entry_offsets"]
    sample = torch.repeat_interleave(torch.arange(n), off[1:] - off[:-1])
    s.index_put_((sample, 2 + b["entry_class"], b["entry_pixel"]), b["entry_weight"], accumulate=True)
    return s.reshape(n, k + 2, c, c)


def with_goal_similarity(s, g, table):
    """Appends the per-pixel goal similarity sum_k S_k (E_k . g) as one more input channel."""
    sim = torch.einsum("bkhw,bk->bhw", s[:, 2:], g @ table.T)
    return torch.cat([s, sim[:, None]], 1)


def forward_goal_similarity(model, s, g, table):
    """forward_folded with the extra similarity channel (patch_embed has C + 3 inputs)."""
    w = model.patch_embed.weight
    c = table.shape[1]
    wf = torch.einsum("kc,ocij->okij", table, w[:, 2:2 + c])
    w2 = torch.cat([w[:, :2], wf, w[:, 2 + c:]], 1)
    x = with_goal_similarity(s, g, table)
    return model.from_tokens(F.conv2d(x, w2, model.patch_embed.bias, stride=model.patch), g)


def learning_rate(o, step, total):
    """ovexp::train::learning_rate: linear warm-up, then cosine decay to min_lr."""
    warm = o.get("warmup_steps", 0)
    if step < warm:
        return o["lr"] * (step + 1) / warm
    t = (step - warm) / max(total - warm, 1)
    return o.get("min_lr", 0.0) + 0.5 * (o["lr"] - o.get("min_lr", 0.0)) * (1 + math.cos(math.pi * min(t, 1.0)))


def average_precision(scores, labels):
    """ovexp::eval::offline::average_precision (ties broken by order)."""
    order = torch.sort(scores, descending=True, stable=True).indices
    lab = labels[order].double()
    pos = lab.sum()
    if pos == 0:
        return 0.0
    tp = torch.cumsum(lab, 0)
    ranks = torch.arange(1, len(lab) + 1, dtype=torch.float64)
    return float((tp / ranks * lab).sum() / pos)


def bce(logits, target, pos_weight):
    pw = None if pos_weight is None else torch.tensor(pos_weight)
    return F.binary_cross_entropy_with_logits(logits, target, pos_weight=pw)


def base_rate_loss(y):
    y = min(max(y, 1e-12), 1 - 1e-12)
    return -(y * math.log(y) + (1 - y) * math.log(1 - y))


def forward_plain(model, s, g, table):
    return model.forward_folded(s, g, table)


@torch.no_grad()
def validate(model, forward, files, table, k, c, cfg):
    model.eval()
    all_cells = cfg["data"].get("target") in ("visible_goal", "visible_any")
    total, n, ap, chance, scored = 0.0, 0, 0.0, 0.0, 0
    for f in files:
        b = load_file(f)
        s, y = densify(b, k, c), b["target"][:, None]
        logits = forward(model, s, table[b["goal"]], table)
        total += float(bce(logits, y, cfg["optim"].get("pos_weight"))) * len(y)
        n += len(y)
        for i in range(len(y)):
            keep = torch.ones(c * c, dtype=torch.bool) if all_cells else (b["planes"][i, 1].reshape(-1) == 0)
            lab = y[i, 0].reshape(-1)[keep] > 0.5
            if lab.sum() == 0:
                continue
            ap += average_precision(logits[i, 0].reshape(-1)[keep], lab)
            chance += float(lab.double().mean())
            scored += 1
    model.train()
    return total / max(n, 1), (ap / scored if scored else None), (chance / scored if scored else None)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("export")
    ap.add_argument("--out", required=True)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--eval-every", type=int, default=0, help="validate every N steps too (default: per epoch)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--goal-similarity", action="store_true",
                    help="experiment, not ovexp's model: add the per-pixel goal similarity sum_k S_k (E_k . g) as an input channel")
    a = ap.parse_args()
    forward = forward_goal_similarity if a.goal_similarity else forward_plain
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    meta = json.load(open(os.path.join(a.export, "export.json")))
    if meta.get("format") != "ovexp-train-export-1":
        sys.exit(f"{a.export}/export.json: format {meta.get('format')!r}, expected ovexp-train-export-1")
    cfg, c, k = meta["config"], meta["crop"], meta["classes"]
    table = load_file(os.path.join(a.export, "table.safetensors"))["classes"]
    mc = cfg["model"]
    kwargs = {key: v for key, v in mc.items() if key in inspect.signature(GoalPredictor.__init__).parameters}
    model = GoalPredictor(**kwargs)
    if a.goal_similarity:
        p = model.patch
        model.patch_embed = torch.nn.Conv2d(mc["embed_dim"] + 3, model.patch_embed.out_channels, p, p)
    with torch.no_grad():
        if mc.get("output_prior"):
            p = mc["output_prior"]
            model.decoder.up2.bias.fill_(math.log(p / (1 - p)))
        if mc.get("film_gamma_bias") is not None:
            model.film.gamma.bias.fill_(mc["film_gamma_bias"])
    o = cfg["optim"]
    opt = torch.optim.AdamW(model.parameters(), lr=o["lr"], betas=(0.9, 0.999), eps=1e-8, weight_decay=o.get("weight_decay", 0.0))
    train_files = sorted(os.listdir(os.path.join(a.export, "train")))
    val_files = [os.path.join(a.export, "val", f) for f in sorted(os.listdir(os.path.join(a.export, "val")))]
    total, per_epoch = meta["total_steps"], meta["steps_per_epoch"]
    os.makedirs(a.out, exist_ok=True)
    log = open(os.path.join(a.out, "metrics.jsonl"), "w")
    losses, ysum, ycells, t0 = [], 0.0, 0, time.time()
    for step, f in enumerate(train_files):
        b = load_file(os.path.join(a.export, "train", f))
        s, y = densify(b, k, c), b["target"][:, None]
        ysum, ycells = ysum + float(y.sum()), ycells + y.numel()
        for g in opt.param_groups:
            g["lr"] = learning_rate(o, step, total)
        loss = bce(forward(model, s, table[b["goal"]], table), y, o.get("pos_weight"))
        opt.zero_grad()
        loss.backward()
        if o.get("grad_clip"):
            torch.nn.utils.clip_grad_norm_(model.parameters(), o["grad_clip"])
        opt.step()
        losses.append(float(loss.detach()))
        done = step + 1
        if done % per_epoch == 0 or done == len(train_files) or (a.eval_every and done % a.eval_every == 0):
            vl, vap, vch = validate(model, forward, val_files, table, k, c, cfg) if val_files else (None, None, None)
            rec = {"epoch": (done - 1) // per_epoch, "step": done, "train_loss": sum(losses) / len(losses),
                   "train_base_rate_loss": base_rate_loss(ysum / max(ycells, 1)), "val_loss": vl, "val_ap": vap,
                   "val_chance_ap": vch, "lr": learning_rate(o, done, total), "seconds": time.time() - t0}
            log.write(json.dumps(rec) + "\n")
            log.flush()
            print(json.dumps(rec), flush=True)
            if done % per_epoch == 0:  # like ovexp: train loss and base rate are epoch means so far
                losses, ysum, ycells = [], 0.0, 0
    torch.save(model.state_dict(), os.path.join(a.out, "model.pt"))


if __name__ == "__main__":
    main()
