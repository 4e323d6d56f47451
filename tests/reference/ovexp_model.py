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
                 dropout=0.1, activation="relu", crop=720, decoder_channels=(64, 32), up_strides=(4, 4)):
        super().__init__()
        self.patch = patch
        n = (crop // patch) ** 2
        self.patch_embed = nn.Conv2d(embed_dim + 2, patch_dim, patch, patch)
        self.pos_embed = nn.Parameter(torch.randn(n, patch_dim) * 0.02)
        self.film = Film(patch_dim, embed_dim, hidden)
        layer = nn.TransformerEncoderLayer(hidden, heads, feed_forward, dropout, activation=activation, batch_first=True)
        self.encoder = nn.TransformerEncoder(layer, layers, enable_nested_tensor=False)
        self.decoder = Decoder(hidden, decoder_channels, up_strides)

    def from_tokens(self, t, g):
        B, D, h, w = t.shape
        t = t.flatten(2).transpose(1, 2) + self.pos_embed
        f = self.film.gamma(g)[:, None] * self.film.h(t) + self.film.beta(g)[:, None]
        z = self.encoder(f)
        return self.decoder(z.transpose(1, 2).reshape(B, -1, h, w))

    def forward(self, x, g):
        """x [B, C+2, M, M] (obstacle, explored, C features), g [B, C] -> logits [B, 1, M, M]"""
        return self.from_tokens(F.conv2d(x, self.patch_embed.weight, self.patch_embed.bias, stride=self.patch), g)

    def forward_folded(self, s, g, table):
        """s [B, K+2, M, M] class weights, table [K, C]: the patch weights folded, W' = W E^T."""
        W = self.patch_embed.weight
        Wf = torch.einsum("kc,ocij->okij", table, W[:, 2:])
        W2 = torch.cat([W[:, :2], Wf], 1)
        return self.from_tokens(F.conv2d(s, W2, self.patch_embed.bias, stride=self.patch), g)
