"""The OVExp goal predictor in PyTorch: the same network as ovexp's Rust (burn) model, with the
exact parameter names and layouts of its checkpoints, so an `epoch-NNN.safetensors` written by
`ovexp-train fit` loads into it and gives the same logits.

    from ovexp.torch import GoalPredictor
    model = GoalPredictor.from_checkpoint("run/epoch-003.safetensors")   # eval mode
    logits = model(x, g)               # x [B, C+2, crop, crop], g [B, C] -> [B, 1, crop, crop]
    prob = model.predict(language_map, goal, center=(row, col))          # [M, M], the map's frame

Input channel order: obstacle, explored, then the C text-feature channels (a language map: each
cell's feature is the class-weighted sum of its classes' text embeddings).

Importing this module imports torch; `import ovexp` alone does not. It needs numpy and the
standard library besides, not the `safetensors` package: `load_safetensors` and
`save_safetensors` read and write the format themselves.

The Rust definitions this mirrors: `src/model/mod.rs` (`ModelConfig`, `GoalPredictor`),
`src/model/checkpoint.rs` (names and shapes), `src/eval/policy.rs` (`Predictor::probabilities`,
`crop_window`, `scatter_view`) and `src/embed/warp.rs` (the bilinear read of the window).
"""

from __future__ import annotations

import json
import math
import os
import struct
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = [
    "DEFAULT_CONFIG",
    "ROOM_TYPES",
    "GoalPredictor",
    "crop_window",
    "load_safetensors",
    "save_safetensors",
]

#: The room types of the room head (`model.room_head`), in its channel order (Rust
#: `model::ROOM_TYPES` = `vocab::RoomType::NAMES`).
ROOM_TYPES = (
    "bathroom",
    "bedroom",
    "dining_room",
    "garage",
    "hallway",
    "kitchen",
    "laundry",
    "living_room",
    "office",
    "rec_room",
)

#: Every `ModelConfig` field with the Rust default (`impl Default for ModelConfig`): the paper's
#: model (P = 16, D = 512, hidden 64, 2 post-norm layers, 8 heads, feed-forward 512, crop 720).
DEFAULT_CONFIG = {
    "embed_dim": 384,
    "patch": 16,
    "patch_dim": 512,
    "hidden": 64,
    "layers": 2,
    "heads": 8,
    "feed_forward": 512,
    "dropout": 0.1,
    "activation": "relu",
    "crop": 720,
    "decoder_channels": (64, 32),
    "up_strides": (4, 4),
    "output_prior": None,
    "film_gamma_bias": None,
    "affinity_channels": 0,
    "affinity_rank": 8,
    "input_stride": 1,
    "room_head": False,
}


def _known_keys():
    return ", ".join(DEFAULT_CONFIG)


def _validate(cfg):
    """`ModelConfig::validate`, field by field (ValueError naming the field), plus the types."""
    ints = ["embed_dim", "patch", "patch_dim", "hidden", "layers", "heads", "feed_forward", "crop", "affinity_channels", "affinity_rank", "input_stride"]
    for k in ints:
        v = cfg[k]
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise ValueError(f"model.{k} must be a non-negative integer, not {v!r}")
        cfg[k] = int(v)
    for k in ("decoder_channels", "up_strides"):
        v = cfg[k]
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x <= 0 for x in v):
            raise ValueError(f"model.{k} must be two positive integers, not {v!r}")
        cfg[k] = (int(v[0]), int(v[1]))
    if not isinstance(cfg["room_head"], (bool, np.bool_)):
        raise ValueError(f"model.room_head must be true or false, not {cfg['room_head']!r}")
    cfg["room_head"] = bool(cfg["room_head"])
    for k in ("output_prior", "film_gamma_bias"):
        v = cfg[k]
        if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer))):
            raise ValueError(f"model.{k} must be a number or None, not {v!r}")
        cfg[k] = None if v is None else float(v)
    v = cfg["dropout"]
    if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
        raise ValueError(f"model.dropout must be a number, not {v!r}")
    cfg["dropout"] = float(v)
    if cfg["patch"] == 0 or cfg["crop"] % cfg["patch"] != 0:
        raise ValueError(f"model.crop ({cfg['crop']}) must be a multiple of model.patch ({cfg['patch']})")
    if cfg["up_strides"][0] * cfg["up_strides"][1] != cfg["patch"]:
        raise ValueError(f"model.up_strides {list(cfg['up_strides'])} must multiply to model.patch ({cfg['patch']})")
    if cfg["heads"] == 0 or cfg["hidden"] % cfg["heads"] != 0:
        raise ValueError(f"model.hidden ({cfg['hidden']}) must be a multiple of model.heads ({cfg['heads']})")
    if not 0.0 <= cfg["dropout"] < 1.0:
        raise ValueError(f"model.dropout {cfg['dropout']} is outside [0, 1)")
    if cfg["activation"] not in ("relu", "gelu"):
        raise ValueError(f"model.activation {cfg['activation']!r}: use relu or gelu")
    p = cfg["output_prior"]
    if p is not None and not 0.0 < p < 1.0:
        raise ValueError(f"model.output_prior {p} must lie strictly between 0 and 1 (a probability, e.g. 0.003)")
    if cfg["affinity_channels"] > 0 and cfg["affinity_rank"] == 0:
        raise ValueError("model.affinity_rank must be >= 1 when model.affinity_channels > 0")
    if not 1 <= cfg["input_stride"] <= 8:
        raise ValueError(f"model.input_stride {cfg['input_stride']} must lie in 1..=8 (map cells per input pixel; 1 = 5 cm, 2 = 10 cm)")
    if min(cfg["embed_dim"], cfg["patch_dim"], cfg["layers"], cfg["feed_forward"]) == 0:
        raise ValueError("model dimensions must be positive")
    return cfg


def crop_window(size, window, row, col):
    """The top-left cell `(row0, col0)` of the `window × window` square (at most `size`) around
    map cell `(row, col)`, kept inside a `size × size` map: Rust `eval::policy::crop_window`."""
    c = min(window, size)
    h = c // 2

    def clamp(v):
        return min(max(v - h, 0), size - c)

    return clamp(row), clamp(col)


class Film(nn.Module):
    """FiLM (paper Eq. 4): `γ(g) ⊙ h(tokens) + β(g)`; `h [d', D]`, `gamma`/`beta [d', C]`."""

    def __init__(self, patch_dim, embed_dim, hidden):
        super().__init__()
        self.h = nn.Linear(patch_dim, hidden)
        self.gamma = nn.Linear(embed_dim, hidden)
        self.beta = nn.Linear(embed_dim, hidden)


class Affinity(nn.Module):
    """Goal-affinity channels (`model.affinity_channels` = R, `model.affinity_rank` = q; Rust
    `GoalAffinity`). Per cell with feature f:
    `a_r = relu(Σ_{j<q} (U f)_{rq+j} (V g + v)_{rq+j} + α_r f·g/|g| + c_r) · explored`,
    patch-embedded (`embed`, P × P, stride P) and added to FiLM's output. Linear in f, so on class
    weights it is computed per class and mixed per cell (`from_weights`)."""

    def __init__(self, embed_dim, channels, rank, hidden, patch):
        super().__init__()
        self.r, self.q = channels, rank
        self.u = nn.Linear(embed_dim, channels * rank, bias=False)
        self.v = nn.Linear(embed_dim, channels * rank)
        self.alpha = nn.Parameter(torch.full((channels,), 10.0))
        # θ_r from 0.3 to 0.95 (Rust: 0.3 + 0.65 i / (max(R, 2) - 1)), c_r = -10 θ_r
        theta = [0.3 + 0.65 * i / (max(channels, 2) - 1) for i in range(channels)]
        self.c = nn.Parameter(torch.tensor([-10.0 * t for t in theta], dtype=torch.float32))
        self.embed = nn.Conv2d(channels, hidden, patch, patch)

    def scores(self, x, g):
        """Linear scores: features `x [B, L, C]` (L cells or classes), goal `g [B, C]` → `[B, L, R]`."""
        B, L, _ = x.shape
        bilinear = (self.u(x) * self.v(g)[:, None]).reshape(B, L, self.r, self.q).sum(-1)
        unit = F.normalize(g, dim=-1, eps=1e-12)
        return bilinear + (x @ unit[:, :, None]) * self.alpha

    def tokens(self, lin, explored):
        """Scores `lin [B, R, M, M]`, explored plane `[B, 1, M, M]` → tokens `[B, n, hidden]`."""
        a = F.relu(lin + self.c[None, :, None, None]) * explored
        return self.embed(a).flatten(2).transpose(1, 2)

    def from_map(self, x, g):
        """Language map `x [B, C+2, M, M]`, goal `[B, C]` → tokens `[B, n, hidden]`."""
        B, _, M, _ = x.shape
        lin = self.scores(x[:, 2:].flatten(2).transpose(1, 2), g).transpose(1, 2).reshape(B, self.r, M, M)
        return self.tokens(lin, x[:, 1:2])

    def from_weights(self, s, g, table):
        """Class weights `s [B, K+2, M, M]`, goal `[B, C]`, table `[K, C]` → tokens `[B, n, hidden]`."""
        per_class = self.scores(table[None].expand(len(g), *table.shape), g)  # [B, K, R]
        return self.tokens(torch.einsum("bkhw,bkr->brhw", s[:, 2:], per_class), s[:, 1:2])


class EncoderLayer(nn.Module):
    """`torch.nn.TransformerEncoderLayer` (post-norm, batch first) with its parameter names
    (`self_attn.in_proj_weight [3d, d]`, `self_attn.out_proj`, `linear1`, `linear2`, `norm1`,
    `norm2`), written out so that its arithmetic does not depend on PyTorch's fast paths (Rust
    `EncoderLayer`): `x = norm1(x + drop(attn(x)))`, `x = norm2(x + drop(linear2(drop(act(linear1(x))))))`,
    dropout also on the attention weights."""

    def __init__(self, d, heads, feed_forward, dropout, activation):
        super().__init__()
        self.heads = heads
        # MultiheadAttention only for its parameters and initialisation (xavier-uniform in_proj,
        # zero biases), as Rust draws them.
        self.self_attn = nn.MultiheadAttention(d, heads, dropout=dropout, batch_first=True)
        self.linear1 = nn.Linear(d, feed_forward)
        self.linear2 = nn.Linear(feed_forward, d)
        self.norm1 = nn.LayerNorm(d, eps=1e-5)
        self.norm2 = nn.LayerNorm(d, eps=1e-5)
        self.p = dropout
        self.gelu = activation == "gelu"

    def forward(self, x):
        """`[B, n, d]` → `[B, n, d]`."""
        B, n, d = x.shape
        h = self.heads
        hd = d // h
        qkv = F.linear(x, self.self_attn.in_proj_weight, self.self_attn.in_proj_bias)  # [B, n, 3d]
        q, k, v = qkv.reshape(B, n, 3, h, hd).permute(2, 0, 3, 1, 4)  # each [B, h, n, hd]
        att = torch.softmax((q @ k.transpose(-1, -2)) * (1.0 / math.sqrt(hd)), dim=-1)
        att = F.dropout(att, self.p, self.training)
        ctx = (att @ v).transpose(1, 2).reshape(B, n, d)
        x = self.norm1(x + F.dropout(self.self_attn.out_proj(ctx), self.p, self.training))
        inner = self.linear1(x)
        inner = F.gelu(inner) if self.gelu else F.relu(inner)
        ff = self.linear2(F.dropout(inner, self.p, self.training))
        return self.norm2(x + F.dropout(ff, self.p, self.training))


class Encoder(nn.Module):
    """`layers` encoder layers (`encoder.layers.{i}.*`, as `nn.TransformerEncoder` names them)."""

    def __init__(self, layers):
        super().__init__()
        self.layers = nn.ModuleList(layers)

    def forward(self, x):
        """`[B, n, d]` → `[B, n, d]`."""
        for layer in self.layers:
            x = layer(x)
        return x


class Decoder(nn.Module):
    """Conv 3×3 + ReLU, ConvT (k = stride = `up_strides[0]`) + ReLU, ConvT (`up_strides[1]`) to
    the goal logit; with `room_head` a 1×1 conv (`rooms`) on the features before the last ConvT."""

    def __init__(self, hidden, channels, strides, room_head):
        super().__init__()
        self.strides = tuple(strides)
        self.conv = nn.Conv2d(hidden, channels[0], 3, padding=1)
        self.up1 = nn.ConvTranspose2d(channels[0], channels[1], strides[0], strides[0])
        self.up2 = nn.ConvTranspose2d(channels[1], 1, strides[1], strides[1])
        self.rooms = nn.Conv2d(channels[1], len(ROOM_TYPES), 1) if room_head else None

    def features(self, z):
        """`[B, d', h, w]` → `[B, c1, h·k0, w·k0]` (after up1 and its ReLU)."""
        return F.relu(self.up1(F.relu(self.conv(z))))

    def forward(self, z):
        """`[B, d', h, w]` → goal logits `[B, 1, h·P, w·P]`."""
        return self.up2(self.features(z))

    def heads(self, z):
        """`[B, d', h, w]` → (goal logits `[B, 1, h·P, w·P]`, room logits `[B, R, h·k0, w·k0]` or None)."""
        f = self.features(z)
        return self.up2(f), (self.rooms(f) if self.rooms is not None else None)


class GoalPredictor(nn.Module):
    """The OVExp goal predictor (paper Sec. 3.4; Rust `model::GoalPredictor`): a P × P patch
    embedding of the `(C+2)`-channel map, a positional embedding, FiLM on the goal embedding
    (plus the goal-affinity tokens with `affinity_channels > 0`), `layers` post-norm transformer
    layers and a convolutional decoder back to one goal logit per input pixel.

    Every keyword is a field of Rust's `ModelConfig` (`config.json["model"]`), with its default
    (`DEFAULT_CONFIG`); any other keyword is a TypeError. `output_prior` (the goal logit's
    initial bias: logit(p)) and `film_gamma_bias` (the initial `film.gamma.bias`) only change
    the initialisation, as in `ModelConfig::init`; `input_stride` only changes how
    `input_window` and `predict` read the map (the network is the same).

    Parameters (`state_dict()`), exactly the names and shapes of `checkpoint::state_dict`:
    `patch_embed.{weight [D, C+2, P, P], bias [D]}`, `pos_embed [(crop/P)², D]`,
    `film.{h [d', D], gamma [d', C], beta [d', C]}.{weight, bias}`,
    `encoder.layers.{i}.{self_attn.in_proj_weight [3d', d'], self_attn.in_proj_bias,
    self_attn.out_proj.*, linear1.*, linear2.*, norm1.*, norm2.*}`,
    `affinity.{u.weight [Rq, C], v.weight [Rq, C], v.bias, alpha [R], c [R], embed.weight
    [d', R, P, P], embed.bias}` (with `affinity_channels` R > 0),
    `decoder.{conv [c0, d', 3, 3], up1 [c0, c1, k0, k0], up2 [c1, 1, k1, k1]}.{weight, bias}`
    and `decoder.rooms.{weight [10, c1, 1, 1], bias}` (with `room_head`).

    Attributes: `config` (the full model config, a dict as `config.json` writes it), `crop`,
    `patch`, `input_stride`, `window` (`crop × input_stride` map cells).
    """

    def __init__(
        self,
        *,
        embed_dim=384,
        patch=16,
        patch_dim=512,
        hidden=64,
        layers=2,
        heads=8,
        feed_forward=512,
        dropout=0.1,
        activation="relu",
        crop=720,
        decoder_channels=(64, 32),
        up_strides=(4, 4),
        output_prior=None,
        film_gamma_bias=None,
        affinity_channels=0,
        affinity_rank=8,
        input_stride=1,
        room_head=False,
        **unknown,
    ):
        if unknown:
            names = ", ".join(repr(k) for k in sorted(unknown))
            raise TypeError(f"GoalPredictor: unknown model config key(s) {names}; the known keys are {_known_keys()}")
        super().__init__()
        cfg = _validate(dict(
            embed_dim=embed_dim, patch=patch, patch_dim=patch_dim, hidden=hidden, layers=layers, heads=heads,
            feed_forward=feed_forward, dropout=dropout, activation=activation, crop=crop,
            decoder_channels=decoder_channels, up_strides=up_strides, output_prior=output_prior,
            film_gamma_bias=film_gamma_bias, affinity_channels=affinity_channels, affinity_rank=affinity_rank,
            input_stride=input_stride, room_head=room_head,
        ))
        self.config = {k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.items()}
        self.embed_dim = cfg["embed_dim"]
        self.patch = cfg["patch"]
        self.crop = cfg["crop"]
        self.input_stride = cfg["input_stride"]
        self.up_strides = cfg["up_strides"]
        c, p, d, hid = cfg["embed_dim"], cfg["patch"], cfg["patch_dim"], cfg["hidden"]
        n = (cfg["crop"] // p) ** 2
        self.patch_embed = nn.Conv2d(c + 2, d, p, p)
        self.pos_embed = nn.Parameter(torch.randn(n, d) * 0.02)
        self.film = Film(d, c, hid)
        self.encoder = Encoder([EncoderLayer(hid, cfg["heads"], cfg["feed_forward"], cfg["dropout"], cfg["activation"]) for _ in range(cfg["layers"])])
        # registered in checkpoint::state_dict's order
        self.affinity = Affinity(c, cfg["affinity_channels"], cfg["affinity_rank"], hid, p) if cfg["affinity_channels"] > 0 else None
        self.decoder = Decoder(hid, cfg["decoder_channels"], cfg["up_strides"], cfg["room_head"])
        # ModelConfig::init: the initialisation options
        with torch.no_grad():
            if cfg["output_prior"] is not None:
                prior = cfg["output_prior"]
                self.decoder.up2.bias.fill_(math.log(prior / (1.0 - prior)))
            if cfg["film_gamma_bias"] is not None:
                self.film.gamma.bias.fill_(cfg["film_gamma_bias"])

    @property
    def window(self):
        """The side of the map window the model reads, in map cells: `crop × input_stride`."""
        return self.crop * self.input_stride

    # ---------------------------------------------------------------- checkpoints

    @classmethod
    def from_checkpoint(cls, path, strict=True, map_location="cpu"):
        """Loads an ovexp checkpoint: `path` (`epoch-NNN.safetensors`) with the `config.json`
        beside it, whose `model` object is the config. The weights must match the config: with
        `strict`, every parameter present and nothing else; shapes always. Errors name the file
        and the problem (FileNotFoundError for a missing file, ValueError otherwise).

        Returns the module on `map_location` (a device or its name), in eval mode.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such checkpoint file")
        cfg_path = path.with_name("config.json")
        if not cfg_path.is_file():
            raise FileNotFoundError(f"{cfg_path}: no config.json beside the checkpoint {path.name} (ovexp-train fit writes one)")
        try:
            meta = json.loads(cfg_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ValueError(f"{cfg_path}: not a checkpoint config: {e}") from None
        model_cfg = meta.get("model") if isinstance(meta, dict) else None
        if not isinstance(model_cfg, dict):
            raise ValueError(f"{cfg_path}: no `model` object (the model config)")
        unknown = sorted(set(model_cfg) - set(DEFAULT_CONFIG))
        if unknown:
            raise ValueError(f"{cfg_path}: `model` has unknown key(s) {', '.join(map(repr, unknown))}; the known keys are {_known_keys()}")
        try:
            model = cls(**model_cfg)
        except ValueError as e:
            raise ValueError(f"{cfg_path}: {e}") from None
        model.load_checkpoint_weights(path, strict=strict, config_path=cfg_path)
        return model.to(map_location).eval()

    def load_checkpoint_weights(self, path, strict=True, config_path=None):
        """Loads the safetensors file `path` into this module (on its current device), with the
        checks of `from_checkpoint`: missing or unexpected tensors (with `strict`), a wrong shape,
        a non-float dtype or NaN / infinite values are ValueErrors naming the file and the tensor.
        Returns self."""
        path = Path(path)
        tensors = load_safetensors(path)
        expected = self.state_dict()
        against = f"the model config{f' in {config_path}' if config_path else ''}"
        missing = [k for k in expected if k not in tensors]
        unexpected = [k for k in tensors if k not in expected]
        if strict and (missing or unexpected):
            parts = []
            if missing:
                parts.append(f"missing tensor(s) {_some(missing)}")
            if unexpected:
                parts.append(f"unexpected tensor(s) {_some(unexpected)}")
            raise ValueError(f"{path}: {'; '.join(parts)}: the checkpoint does not match {against}")
        loaded = {}
        for name, target in expected.items():
            if name not in tensors:
                continue
            a = tensors[name]
            if tuple(a.shape) != tuple(target.shape):
                raise ValueError(f"{path}: tensor {name} has shape {list(a.shape)}, {against} needs {list(target.shape)}")
            if a.dtype.kind != "f":
                raise ValueError(f"{path}: tensor {name} is {a.dtype}, not floating point")
            if not np.isfinite(a).all():
                raise ValueError(f"{path}: tensor {name} holds NaN or infinite values")
            loaded[name] = torch.from_numpy(np.ascontiguousarray(a)).to(dtype=target.dtype, device=target.device)
        self.load_state_dict(loaded, strict=False)
        return self

    def save_checkpoint(self, path, metadata=None):
        """Writes the weights as safetensors (F32, the names of `state_dict()`) to `path` and the
        config to `config.json` beside it, as `{"model": config}` (a checkpoint Rust's
        `checkpoint::load` reads; `ovexp-eval` also needs the run's vocabulary and table in
        `config.json`, which this does not write)."""
        path = Path(path)
        save_safetensors(path, self.state_dict(), metadata={"format": "pt", **(metadata or {})})
        path.with_name("config.json").write_text(json.dumps({"model": self.config}, indent=2) + "\n", encoding="utf-8")

    # ---------------------------------------------------------------- the network

    def _check(self, x, g, channels, what):
        if x.dim() != 4 or x.shape[1] != channels or x.shape[2] != self.crop or x.shape[3] != self.crop:
            raise ValueError(f"GoalPredictor: {what} must be [B, {channels}, {self.crop}, {self.crop}] (the model's crop), not {list(x.shape)}")
        if g.dim() != 2 or g.shape[0] != x.shape[0] or g.shape[1] != self.embed_dim:
            raise ValueError(f"GoalPredictor: the goal must be [B, {self.embed_dim}] with B = {x.shape[0]}, not {list(g.shape)}")

    def encode(self, tokens, g, affinity=None):
        """Patch embeddings `tokens [B, D, h, w]` (bias included), goal `g [B, C]`, affinity tokens
        `[B, h·w, d']` or None → transformer output `[B, d', h, w]`."""
        B, _, h, w = tokens.shape
        t = tokens.flatten(2).transpose(1, 2) + self.pos_embed  # [B, n, D]
        f = self.film.gamma(g)[:, None] * self.film.h(t) + self.film.beta(g)[:, None]
        if affinity is not None:
            f = f + affinity
        z = self.encoder(f)
        return z.transpose(1, 2).reshape(B, -1, h, w)

    def forward_heads(self, x, g):
        """Map `x [B, C+2, S, S]` (obstacle, explored, C features; S = `crop`), goal `g [B, C]` →
        (goal logits `[B, 1, S, S]`, room-type logits `[B, 10, S/k1, S/k1]` in `ROOM_TYPES`
        order, k1 = `up_strides[1]`; None without `room_head`)."""
        self._check(x, g, self.embed_dim + 2, "the map")
        aff = self.affinity.from_map(x, g) if self.affinity is not None else None
        tokens = F.conv2d(x, self.patch_embed.weight, self.patch_embed.bias, stride=self.patch)
        return self.decoder.heads(self.encode(tokens, g, aff))

    def forward(self, x, g):
        """Map `x [B, C+2, S, S]` (obstacle, explored, C features; S = `crop`), goal `g [B, C]` →
        goal logits `[B, 1, S, S]`."""
        self._check(x, g, self.embed_dim + 2, "the map")
        aff = self.affinity.from_map(x, g) if self.affinity is not None else None
        tokens = F.conv2d(x, self.patch_embed.weight, self.patch_embed.bias, stride=self.patch)
        return self.decoder(self.encode(tokens, g, aff))

    def forward_folded(self, s, g, table):
        """Class weights `s [B, K+2, S, S]` (obstacle, explored, K class weights), goal `g [B, C]`,
        class table `table [K, C]` → goal logits `[B, 1, S, S]`: the class table folded into the
        patch weights (`W' = W·E`), equal to `forward` on the language map `Σ_k s_k E_k`."""
        if table.dim() != 2 or table.shape[1] != self.embed_dim:
            raise ValueError(f"GoalPredictor: the class table must be [K, {self.embed_dim}], not {list(table.shape)}")
        self._check(s, g, table.shape[0] + 2, "the class weights")
        W = self.patch_embed.weight
        folded = torch.einsum("kc,ocij->okij", table, W[:, 2:])
        W2 = torch.cat([W[:, :2], folded], 1)
        aff = self.affinity.from_weights(s, g, table) if self.affinity is not None else None
        tokens = F.conv2d(s, W2, self.patch_embed.bias, stride=self.patch)
        return self.decoder(self.encode(tokens, g, aff))

    # ---------------------------------------------------------------- whole maps

    def _as_map(self, language_map):
        if isinstance(language_map, np.ndarray):
            language_map = np.ascontiguousarray(language_map)
        t = torch.as_tensor(language_map)
        dev, dt = self.patch_embed.weight.device, self.patch_embed.weight.dtype
        t = t.to(device=dev, dtype=dt)
        if t.dim() != 3 or t.shape[1] != t.shape[2] or t.shape[0] != self.embed_dim + 2:
            raise ValueError(f"GoalPredictor: the language map must be ({self.embed_dim + 2}, M, M) (obstacle, explored, {self.embed_dim} features), not {tuple(t.shape)}")
        return t

    def _placement(self, m, center):
        """(row0, col0) of the window of a map of side m around `center`."""
        if isinstance(center, (int, np.integer)) and not isinstance(center, bool):
            row, col = divmod(int(center), m)
        else:
            try:
                row, col = (int(v) for v in center)
            except (TypeError, ValueError):
                raise ValueError(f"GoalPredictor: center must be (row, col) (or a flat cell index), not {center!r}") from None
        if not (0 <= row < m and 0 <= col < m):
            raise ValueError(f"GoalPredictor: center {(row, col)} is outside the {m} x {m} map")
        s = self.input_stride
        if m // s < self.crop:
            # Rust's Predictor shrinks its crop to M / s here, which the positional embedding
            # (crop / P)² rows does not fit: no prediction is defined.
            raise ValueError(f"GoalPredictor: the map ({m} x {m} cells) is smaller than the model's window ({self.window} cells = crop {self.crop} x input_stride {s})")
        return crop_window(m, self.window, row, col)

    def _taps(self, start, m, device):
        """The bilinear read along one axis (Rust `Warp` with scale s, no rotation): output pixel
        r reads map coordinate `start + (r + 0.5)·s - 0.5`. → indices `[2, crop]` and weights
        `[2, crop]` (0 for taps outside the map)."""
        s, crop = self.input_stride, self.crop
        win = crop * s
        r = np.arange(crop, dtype=np.float32)
        center = np.float32(start) + np.float32(win) / np.float32(2.0)
        pos = center + (r + np.float32(0.5) - np.float32(crop) / np.float32(2.0)) * np.float32(s) - np.float32(0.5)
        p0 = np.floor(pos)
        frac = pos - p0
        idx = np.stack([p0, p0 + 1]).astype(np.int64)
        wt = np.stack([1.0 - frac, frac]).astype(np.float32)
        ok = (idx >= 0) & (idx < m) & (wt > 0)
        wt = np.where(ok, wt, 0.0).astype(np.float32)
        idx = np.clip(idx, 0, m - 1)
        return torch.from_numpy(idx).to(device), torch.from_numpy(wt).to(device)

    def input_window(self, language_map, center):
        """The model input around map cell `center`, as Rust's `Predictor::probabilities` builds it
        (without test-time views): the window of `window = crop × input_stride` cells placed by
        `crop_window` (centred on `center`, kept inside the map), read at every output pixel
        bilinearly at the centre of its `s × s` block (s = `input_stride`; for s = 2 the mean of
        the 2 × 2 block, for s = 1 the cells themselves).

        language_map `(C+2, M, M)` (numpy array or tensor: obstacle, explored, C features),
        center `(row, col)` (or a flat cell index `row·M + col`) → `(C+2, crop, crop)` float
        tensor on the module's device. M must be at least `window`.
        """
        x = self._as_map(language_map)
        m = x.shape[1]
        r0, c0 = self._placement(m, center)
        iy, wy = self._taps(r0, m, x.device)
        ix, wx = self._taps(c0, m, x.device)
        wy, wx = wy.to(x.dtype), wx.to(x.dtype)
        out = torch.zeros(x.shape[0], self.crop, self.crop, dtype=x.dtype, device=x.device)
        # the taps in Rust's order (0, 0), (0, 1), (1, 0), (1, 1); a tap whose weights are all 0
        # (every second tap at s = 1) reads nothing
        for a in range(2):
            if not bool((wy[a] > 0).any()):
                continue
            for b in range(2):
                if not bool((wx[b] > 0).any()):
                    continue
                out += (wy[a][:, None] * wx[b][None, :]) * x[:, iy[a][:, None], ix[b][None, :]]
        return out

    def predict(self, language_map, goal, center):
        """Goal probabilities over the whole map, as Rust's `Predictor::probabilities` with one
        view: σ(logits) of the window around `center` (`input_window`), each output pixel written
        to the `s × s` block of map cells it covers, 0 outside the window. Runs without gradients
        and without dropout (eval mode for the call; the module's mode is restored).

        language_map `(C+2, M, M)` (numpy array or tensor), goal `(C,)`, center `(row, col)` (or a
        flat cell index) → `(M, M)` float tensor on the module's device.
        """
        x = self.input_window(language_map, center)
        m = language_map.shape[-1]
        g = torch.as_tensor(goal).to(device=x.device, dtype=x.dtype).reshape(-1)
        if g.shape[0] != self.embed_dim:
            raise ValueError(f"GoalPredictor: the goal must be ({self.embed_dim},), not {tuple(torch.as_tensor(goal).shape)}")
        was_training = self.training
        try:
            self.eval()
            with torch.no_grad():
                p = torch.sigmoid(self(x[None], g[None])[0, 0])
        finally:
            self.train(was_training)
        s = self.input_stride
        r0, c0 = self._placement(m, center)
        out = torch.zeros(m, m, dtype=p.dtype, device=p.device)
        win = self.window
        out[r0:r0 + win, c0:c0 + win] = p.repeat_interleave(s, 0).repeat_interleave(s, 1)
        return out


def _some(names, k=6):
    shown = ", ".join(names[:k])
    return shown + (f", … ({len(names)} in all)" if len(names) > k else "")


# -------------------------------------------------------------------- safetensors

_DTYPES = {
    "F64": np.dtype("<f8"),
    "F32": np.dtype("<f4"),
    "F16": np.dtype("<f2"),
    "I64": np.dtype("<i8"),
    "I32": np.dtype("<i4"),
    "I16": np.dtype("<i2"),
    "I8": np.dtype("i1"),
    "U64": np.dtype("<u8"),
    "U32": np.dtype("<u4"),
    "U16": np.dtype("<u2"),
    "U8": np.dtype("u1"),
    "BOOL": np.dtype("?"),
}
_NAMES = {v: k for k, v in _DTYPES.items()}
_MAX_HEADER = 100_000_000


def load_safetensors(path):
    """Reads a safetensors file: `{name: numpy array}` (native byte order; BF16 widened to
    float32). ValueError naming the file for anything that is not a well-formed safetensors file
    (header length, JSON, dtypes, shapes against offsets) or holds a dtype this reader lacks;
    FileNotFoundError for a missing file."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such safetensors file") from None
    except IsADirectoryError:
        raise ValueError(f"{path}: a directory, not a safetensors file") from None

    def bad(msg):
        return ValueError(f"{path}: not a safetensors checkpoint: {msg}")

    if len(data) < 8:
        raise bad(f"{len(data)} bytes, shorter than the 8-byte header length; is the file truncated?")
    (n,) = struct.unpack("<Q", data[:8])
    if n > _MAX_HEADER or 8 + n > len(data):
        raise bad(f"header length {n} does not fit the file's {len(data)} bytes; is the file truncated?")
    try:
        header = json.loads(data[8:8 + n].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise bad(f"its header is not JSON ({e})") from None
    if not isinstance(header, dict):
        raise bad("its header is not a JSON object")
    body = memoryview(data)[8 + n:]
    out = {}
    for name, info in header.items():
        if name == "__metadata__":
            continue
        if not isinstance(info, dict) or not {"dtype", "shape", "data_offsets"} <= set(info):
            raise bad(f"tensor {name}: the header entry lacks dtype, shape or data_offsets")
        dtype, shape, offs = info["dtype"], info["shape"], info["data_offsets"]
        if not (isinstance(shape, list) and all(isinstance(d, int) and d >= 0 for d in shape)):
            raise bad(f"tensor {name}: shape {shape!r} is not a list of sizes")
        if not (isinstance(offs, list) and len(offs) == 2 and all(isinstance(o, int) for o in offs) and 0 <= offs[0] <= offs[1] <= len(body)):
            raise bad(f"tensor {name}: data_offsets {offs!r} lie outside the {len(body)} data bytes; is the file truncated?")
        count = int(np.prod(shape, dtype=np.int64))
        raw = body[offs[0]:offs[1]]
        if dtype == "BF16":
            if len(raw) != 2 * count:
                raise bad(f"tensor {name}: {len(raw)} bytes for BF16 {shape}")
            a = (np.frombuffer(raw, dtype="<u2").astype(np.uint32) << 16).view(np.float32)
        elif dtype in _DTYPES:
            dt = _DTYPES[dtype]
            if len(raw) != dt.itemsize * count:
                raise bad(f"tensor {name}: {len(raw)} bytes for {dtype} {shape} ({dt.itemsize * count} expected)")
            a = np.frombuffer(raw, dtype=dt).astype(dt.newbyteorder("="), copy=True)
        else:
            raise ValueError(f"{path}: tensor {name} has dtype {dtype}, which this reader does not support (F32, F16, BF16, F64 and integers)")
        out[name] = a.reshape(shape)
    return out


def save_safetensors(path, tensors, metadata=None):
    """Writes `{name: tensor or numpy array}` as a safetensors file (little-endian, the header
    padded to 8 bytes, tensors in name order; torch tensors are copied to the CPU, BF16 ones
    widened to F32). `metadata`: an optional `{str: str}` for `__metadata__`. Writes atomically
    (a temporary file beside `path`, then a rename)."""
    path = Path(path)
    header, blobs, offset = {}, [], 0
    if metadata:
        header["__metadata__"] = {str(k): str(v) for k, v in metadata.items()}
    for name in sorted(tensors):
        t = tensors[name]
        if isinstance(t, torch.Tensor):
            t = t.detach().cpu()
            if t.dtype == torch.bfloat16:
                t = t.float()
            t = t.numpy()
        a = np.ascontiguousarray(np.asarray(t))
        dt = a.dtype.newbyteorder("<")
        key = _NAMES.get(dt)
        if key is None:
            raise ValueError(f"{path}: tensor {name} has dtype {a.dtype}, which safetensors here does not write")
        b = a.astype(dt, copy=False).tobytes()
        header[name] = {"dtype": key, "shape": list(a.shape), "data_offsets": [offset, offset + len(b)]}
        blobs.append(b)
        offset += len(b)
    h = json.dumps(header, separators=(",", ":")).encode("utf-8")
    h += b" " * (-len(h) % 8)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(struct.pack("<Q", len(h)))
        f.write(h)
        for b in blobs:
            f.write(b)
    os.replace(tmp, path)
