#!/usr/bin/env python3
"""Golden fixture for the burn goal predictor (tests/it/model.rs): a tiny GoalPredictor from
tests/reference/ovexp_model.py with random weights, inputs, and its expected logits (eval mode),
both for a (C+2)-channel map and for the folded class-weight path.

Usage: python3 tests/reference/gen_golden.py   (needs torch, safetensors)
"""
import json, os, sys
import torch
from safetensors.torch import save_file

sys.path.insert(0, os.path.dirname(__file__))
from ovexp_model import GoalPredictor

def write(name, cfg):
    torch.manual_seed(0)
    m = GoalPredictor(**cfg).eval()
    with torch.no_grad():
        for pname, p in m.named_parameters():
            p.copy_(0.3 * torch.randn_like(p) + (1.0 if "norm" in pname and pname.endswith("weight") else 0.0))
    out = os.path.join(os.path.dirname(__file__), "..", "fixtures", name)
    os.makedirs(out, exist_ok=True)
    save_file({k: v.contiguous() for k, v in m.state_dict().items()}, os.path.join(out, "model.safetensors"), metadata={"format": "pt"})
    x = torch.rand(2, 10, 32, 32)
    g = torch.randn(2, 8)
    table = torch.randn(5, 8)
    s = torch.rand(2, 7, 32, 32)
    with torch.no_grad():
        logits = m(x, g)
        folded = m.forward_folded(s, g, table)
    save_file({"x": x, "g": g, "logits": logits, "table": table, "s": s, "logits_folded": folded}, os.path.join(out, "io.safetensors"))
    json.dump(cfg, open(os.path.join(out, "config.json"), "w"), indent=1)
    print(name, "ok", logits.abs().mean().item())


cfg = dict(embed_dim=8, patch=8, patch_dim=16, hidden=8, layers=2, heads=2, feed_forward=16, dropout=0.1,
           activation="relu", crop=32, decoder_channels=[8, 4], up_strides=[2, 4])
write("golden", cfg)
# the goal-affinity channels (model.affinity_channels): same draws for the shared part, then its own
write("golden_affinity", dict(cfg, affinity_channels=3, affinity_rank=2))
