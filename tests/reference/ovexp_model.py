"""PyTorch definition of the OVExp goal predictor with the exact parameter names and layouts of
ovexp's checkpoints (src/model/). `GoalPredictor(**config).load_state_dict(safetensors.torch.load_file(
"model.safetensors"))` loads an ovexp checkpoint; `config` is the "model" object of its config.json.

Input channel order: obstacle, explored, then the C text-feature channels.
"""
import torch
import torch.nn as nn
import torch.nn.functional as F


class Film(nn.Module):
    def __init__(self, patch_dim, embed_dim, hidden):
        super().__init__()
        self.h = nn.Linear(patch_dim, hidden)
        self.gamma = nn.Linear(embed_dim, hidden)
        self.beta = nn.Linear(embed_dim, hidden)


class Affinity(nn.Module):
    """Goal-affinity channels (ovexp's model.affinity_channels = R, affinity_rank = q; src/model/mod.rs
    GoalAffinity): per cell, a_r = relu(sum_{j<q} (U f)_{rq+j} (V g)_{rq+j} + alpha_r f.g/|g| + c_r) * explored,
    patch-embedded and added to FiLM's output. Linear in the cell feature f, so on class weights it is
    computed per class and mixed per cell."""

    def __init__(self, embed_dim, channels, rank, hidden, patch):
        super().__init__()
        self.r, self.q = channels, rank
        self.u = nn.Linear(embed_dim, channels * rank, bias=False)
        self.v = nn.Linear(embed_dim, channels * rank)
        self.alpha = nn.Parameter(torch.full((channels,), 10.0))
        self.c = nn.Parameter(-10.0 * torch.linspace(0.3, 0.95, channels))
        self.embed = nn.Conv2d(channels, hidden, patch, patch)

    def scores(self, x, g):
        """x [B, L, C] (cells or classes), g [B, C] -> [B, L, R]"""
        B, L, _ = x.shape
        bil = (self.u(x) * self.v(g)[:, None]).reshape(B, L, self.r, self.q).sum(-1)
        return bil + (x @ F.normalize(g, dim=-1)[:, :, None]) * self.alpha

    def tokens(self, lin, explored):
        """lin [B, R, M, M], explored [B, 1, M, M] -> [B, n, hidden]"""
        return self.embed(F.relu(lin + self.c[None, :, None, None]) * explored).flatten(2).transpose(1, 2)

    def from_map(self, x, g):
        B, _, M, _ = x.shape
        lin = self.scores(x[:, 2:].flatten(2).transpose(1, 2), g).transpose(1, 2).reshape(B, self.r, M, M)
        return self.tokens(lin, x[:, 1:2])

    def from_weights(self, s, g, table):
        sig = self.scores(table[None].expand(len(g), *table.shape), g)  # [B, K, R]
        return self.tokens(torch.einsum("bkhw,bkr->brhw", s[:, 2:], sig), s[:, 1:2])


class Decoder(nn.Module):
    def __init__(self, hidden, channels, strides):
        super().__init__()
        self.strides = strides
        self.conv = nn.Conv2d(hidden, channels[0], 3, padding=1)
        self.up1 = nn.ConvTranspose2d(channels[0], channels[1], strides[0], strides[0])
        self.up2 = nn.ConvTranspose2d(channels[1], 1, strides[1], strides[1])

    def forward(self, z):
        return self.up2(F.relu(self.up1(F.relu(self.conv(z)))))


class GoalPredictor(nn.Module):
    def __init__(self, embed_dim=384, patch=16, patch_dim=512, hidden=64, layers=2, heads=8, feed_forward=512,
                 dropout=0.1, activation="relu", crop=720, decoder_channels=(64, 32), up_strides=(4, 4),
                 affinity_channels=0, affinity_rank=8):
        super().__init__()
        self.patch = patch
        n = (crop // patch) ** 2
        self.patch_embed = nn.Conv2d(embed_dim + 2, patch_dim, patch, patch)
        self.pos_embed = nn.Parameter(torch.randn(n, patch_dim) * 0.02)
        self.film = Film(patch_dim, embed_dim, hidden)
        layer = nn.TransformerEncoderLayer(hidden, heads, feed_forward, dropout, activation=activation, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.decoder = Decoder(hidden, decoder_channels, up_strides)
        self.affinity = Affinity(embed_dim, affinity_channels, affinity_rank, hidden, patch) if affinity_channels else None

    def from_tokens(self, t, g, affinity=None):
        B, D, h, w = t.shape
        t = t.flatten(2).transpose(1, 2) + self.pos_embed
        f = self.film.gamma(g)[:, None] * self.film.h(t) + self.film.beta(g)[:, None]
        if affinity is not None:
            f = f + affinity
        z = self.encoder(f)
        return self.decoder(z.transpose(1, 2).reshape(B, -1, h, w))

    def forward(self, x, g):
        """x [B, C+2, M, M] (obstacle, explored, C features), g [B, C] -> logits [B, 1, M, M]"""
        aff = self.affinity.from_map(x, g) if self.affinity is not None else None
        return self.from_tokens(F.conv2d(x, self.patch_embed.weight, self.patch_embed.bias, stride=self.patch), g, aff)

    def forward_folded(self, s, g, table):
        """s [B, K+2, M, M] class weights, table [K, C]: the patch weights folded, W' = W E^T."""
        W = self.patch_embed.weight
        Wf = torch.einsum("kc,ocij->okij", table, W[:, 2:])
        W2 = torch.cat([W[:, :2], Wf], 1)
        aff = self.affinity.from_weights(s, g, table) if self.affinity is not None else None
        return self.from_tokens(F.conv2d(s, W2, self.patch_embed.bias, stride=self.patch), g, aff)
