#!/usr/bin/env python3
"""Reference fixtures for ovexp's CLIP text encoder (src/embed/clip.rs).

1. tests/fixtures/clip_tokens.json: token ids of a list of texts by OpenAI's tokenizer (open_clip
   SimpleTokenizer, which is openai/CLIP's simple_tokenizer) and by HF CLIPTokenizer built from
   the same MIT vocabulary (datasets/clip/bpe_simple_vocab_16e6.txt.gz).
2. tests/fixtures/clip_tiny/: a tiny *randomly initialised* CLIPTextModelWithProjection (NOT
   CLIP: vocab 1000, hidden 32, 2 layers, 4 heads, projection 16), config.json, and expected
   `text_embeds` for fixed id rows (SOT 998, EOT 999 = the largest id, as in real CLIP).

Usage: python3 scripts/gen_clip_reference.py   (needs torch, transformers, open_clip_torch, ftfy, regex)
"""
import gzip, json, os
import torch
from transformers import CLIPTextConfig, CLIPTextModelWithProjection, CLIPTokenizer
from open_clip.tokenizer import SimpleTokenizer

here = os.path.dirname(__file__)
fix = os.path.join(here, "..", "tests", "fixtures")
bpe = os.path.join(here, "..", "datasets", "clip", "bpe_simple_vocab_16e6.txt.gz")
openai = SimpleTokenizer(bpe)
# HF tokenizer from the same vocabulary
merges = gzip.open(bpe).read().decode("utf-8").split("\n")[1:49152 - 256 - 2 + 1]
tmp = "/tmp/ovexp_clip_tok"
os.makedirs(tmp, exist_ok=True)
vocab = {{"<start_of_text>": "<|startoftext|>", "<end_of_text>": "<|endoftext|>"}.get(k, k): v for k, v in openai.encoder.items()}
json.dump(vocab, open(f"{tmp}/vocab.json", "w"))
open(f"{tmp}/merges.txt", "w").write("#version: 0.2\n" + "\n".join(merges) + "\n")
hf = CLIPTokenizer(f"{tmp}/vocab.json", f"{tmp}/merges.txt")
texts = ["chair", "tv monitor", "a photo of a sofa", "potted plant", "toilet", "kitchen cabinet", "tvmonitor",
         "pottedplant", "chest_of_drawers", "Potted-Plant!!", "  sofa   bed  ", "it's a bathtub", "bed 2", "café",
         "a photo of a refrigerator.", " ".join(["chair"] * 80)]
cases = []
for t in texts:
    a = [49406] + openai.encode(t) + [49407]
    if len(a) > 77:
        a = a[:77]; a[-1] = 49407
    b = hf(t, truncation=True, max_length=77)["input_ids"]
    cases.append({"text": t, "ids": a, "hf_agrees": a == b})
json.dump({"generator": "scripts/gen_clip_reference.py", "vocab_sha256": __import__("hashlib").sha256(open(bpe, "rb").read()).hexdigest(),
           "cases": cases}, open(os.path.join(fix, "clip_tokens.json"), "w"), indent=1)

torch.manual_seed(0)
cfg = CLIPTextConfig(vocab_size=1000, hidden_size=32, intermediate_size=64, num_hidden_layers=2, num_attention_heads=4,
                     max_position_embeddings=77, projection_dim=16, hidden_act="quick_gelu", layer_norm_eps=1e-5,
                     bos_token_id=998, eos_token_id=2, pad_token_id=1)
model = CLIPTextModelWithProjection(cfg).eval()
with torch.no_grad():  # strong weights: HF's default init gives nearly constant outputs
    for name, p in model.named_parameters():
        if "layer_norm" in name and name.endswith("weight"):
            p.copy_(1.0 + 0.1 * torch.randn_like(p))
        else:
            p.copy_(0.3 * torch.randn_like(p))
out = os.path.join(fix, "clip_tiny")
os.makedirs(out, exist_ok=True)
model.save_pretrained(out, safe_serialization=True)
rows = [[998, 5, 999], [998, 10, 11, 12, 13, 999], [998] + list(range(100, 175)) + [999]]
expected = []
with torch.no_grad():
    for r in rows:
        o = model(torch.tensor([r]))
        expected.append({"ids": r, "text_embeds": [round(float(v), 7) for v in o.text_embeds[0]]})
json.dump({"generator": "scripts/gen_clip_reference.py", "note": "random weights, NOT CLIP", "cases": expected},
          open(os.path.join(out, "expected.json"), "w"), indent=1)
for f in os.listdir(out):
    if f not in ("model.safetensors", "config.json", "expected.json"):
        os.remove(os.path.join(out, f))
print("ok", sum(c["hf_agrees"] for c in cases), "/", len(cases), "agree with HF")
