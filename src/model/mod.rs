//! The OVExp goal predictor (paper Sec. 3.4): patch embedding of a `(C + 2)`-channel language
//! map, FiLM conditioning on the goal embedding, a small transformer, and a convolutional decoder
//! back to a per-cell goal logit map.
//!
//! Parameters are named and laid out as the PyTorch reference (`tests/reference/ovexp_model.py`):
//! `patch_embed.{weight [D, C+2, P, P], bias}`, `pos_embed [n, D]`, `film.{h,gamma,beta}.*`,
//! `encoder.layers.{i}.*` exactly as `torch.nn.TransformerEncoderLayer` (fused
//! `self_attn.in_proj_weight [3d, d]`), `decoder.{conv,up1,up2}.*`; linear weights `[out, in]`.
//! Checkpoints ([`checkpoint`]) are safetensors with these names, loadable by `load_state_dict`.

pub mod attention;
pub mod checkpoint;
pub mod host;
pub mod patch_kernel;
pub mod profile;

use burn::module::{Module, Param};
use burn::nn::{Dropout, DropoutConfig};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::module::{conv_transpose2d, conv2d};
use burn::tensor::ops::{ConvOptions, ConvTransposeOptions};
use burn::tensor::{Device, Tensor};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Held by whoever seeds burn's backend RNG and then draws from it (dropout in a training step):
/// burn keeps one RNG per backend for the whole process, so two fits in one process (tests, a
/// notebook-style driver) would otherwise interleave their draws.
pub static BACKEND_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Architecture settings. Defaults are the paper's (Sec. 3.4, 4.2): P = 16, D = 512, hidden 64,
/// 2 layers, 8 heads, feed-forward 512, dropout 0.1, post-norm, ReLU, crop 720.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Text-embedding dimension C (MiniLM 384, CLIP 512).
    pub embed_dim: usize,
    /// Patch size P (the paper's ablation: 16, 24, 36).
    pub patch: usize,
    /// Patch-embedding width D.
    pub patch_dim: usize,
    /// FiLM / transformer width d'.
    pub hidden: usize,
    pub layers: usize,
    pub heads: usize,
    pub feed_forward: usize,
    pub dropout: f64,
    /// `relu` (PyTorch default) or `gelu`.
    pub activation: String,
    /// Input side (the training crop); the positional embedding has `(crop / P)²` rows.
    pub crop: usize,
    /// Decoder widths: conv 3×3 (hidden → `decoder_channels[0]`), then up1 → `decoder_channels[1]`.
    pub decoder_channels: [usize; 2],
    /// Kernel = stride of the two transposed convolutions; their product must equal P.
    pub up_strides: [usize; 2],
    /// Initial goal probability: the output bias starts at logit(p) instead of PyTorch's default
    /// (the prior-probability initialisation of Lin et al. 2017, RetinaNet). Goal cells are
    /// ~0.1–1 % of a crop, so a default-initialised model spends its first hundreds of steps
    /// learning that base rate; short runs (the demo) set it. `None` (the default) = the
    /// reference's initialisation; the paper does not say.
    pub output_prior: Option<f64>,
    /// Initial bias of FiLM's γ (`film.gamma.bias`). The reference's default initialisation
    /// (uniform ±1/√C) with unit-norm goal embeddings starts γ(g) at ~0.03, so the map features
    /// reach the transformer damped ~30× and their gradients with them; FiLM (Perez et al.
    /// 2018) starts γ near 1 instead. `None` = the reference's initialisation.
    pub film_gamma_bias: Option<f64>,
    /// Goal-affinity channels R ([`GoalAffinity`]; ours, not the paper's): 0 (the default) is
    /// the paper's model, where the goal meets the map only through FiLM after the 16×16 patch
    /// embedding has pooled each patch. That path did not learn which visible cells are the goal
    /// within a CPU budget (docs/results/2026-12-16-version-1-goal-conditioning.md); R > 0 scores every cell against the goal
    /// before pooling and adds the patch-embedded scores to FiLM's output.
    pub affinity_channels: usize,
    /// Rank q of each affinity channel's learned bilinear form.
    pub affinity_rank: usize,
    /// Map cells per input pixel (ours; 1 = the paper's 5 cm cells). With 2 the model reads the
    /// map at 10 cm — a crop of 240 pixels spans 24 m, a whole house — and its prediction
    /// covers each 2 × 2 block of map cells. The network itself does not change.
    pub input_stride: usize,
    /// A room-type head (ours, not the paper's): a 1×1 convolution on `decoder.up1`'s output
    /// that predicts, for every pixel of that grid (`up_strides[1]` input pixels a side: 40 cm
    /// at 10 cm input), which of the [`ROOM_TYPES`] its room is, unexplored rooms included
    /// (`decoder.rooms`, `[R, c1, 1, 1]`). It is trained with
    /// `optim.room_loss` on procedural houses' layouts and is an auxiliary task: the goal
    /// logits, and so evaluation, never read it. `false` (the default) = the paper's model.
    pub room_head: bool,
}

/// The room types the [`ModelConfig::room_head`] predicts, in its channel order: the names of
/// [`crate::vocab::RoomType::ALL`], the room types procedural houses are built from.
pub const ROOM_TYPES: [&str; 10] = crate::vocab::RoomType::NAMES;

impl Default for ModelConfig {
    fn default() -> Self {
        ModelConfig {
            embed_dim: 384,
            patch: 16,
            patch_dim: 512,
            hidden: 64,
            layers: 2,
            heads: 8,
            feed_forward: 512,
            dropout: 0.1,
            activation: "relu".into(),
            crop: 720,
            decoder_channels: [64, 32],
            up_strides: [4, 4],
            output_prior: None,
            film_gamma_bias: None,
            affinity_channels: 0,
            affinity_rank: 8,
            input_stride: 1,
            room_head: false,
        }
    }
}

impl ModelConfig {
    /// The config for patch size `p` with matching decoder strides (16 = 4×4, 24 = 4×6, 36 = 6×6).
    pub fn with_patch(mut self, p: usize) -> Self {
        self.patch = p;
        self.up_strides = match p {
            16 => [4, 4],
            24 => [4, 6],
            36 => [6, 6],
            8 => [2, 4],
            _ => [p, 1],
        };
        self
    }

    /// Tokens per side.
    pub fn grid(&self) -> usize {
        self.crop / self.patch
    }

    /// Side of the map window the model reads, in map cells: `crop × input_stride`.
    pub fn window(&self) -> usize {
        self.crop * self.input_stride
    }

    /// Checks the values, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(m));
        if self.patch == 0 || self.crop == 0 || self.crop % self.patch != 0 {
            return bad(format!("model.crop ({}) must be a positive multiple of model.patch ({})", self.crop, self.patch));
        }
        if self.up_strides[0] * self.up_strides[1] != self.patch {
            return bad(format!("model.up_strides {:?} must multiply to model.patch ({})", self.up_strides, self.patch));
        }
        if self.heads == 0 || self.hidden % self.heads != 0 {
            return bad(format!("model.hidden ({}) must be a multiple of model.heads ({})", self.hidden, self.heads));
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad(format!("model.dropout {} is outside [0, 1)", self.dropout));
        }
        if !matches!(self.activation.as_str(), "relu" | "gelu") {
            return bad(format!("model.activation {:?}: use relu or gelu", self.activation));
        }
        if let Some(p) = self.output_prior {
            if !(p > 0.0 && p < 1.0) {
                return bad(format!("model.output_prior {p} must lie strictly between 0 and 1 (a probability, e.g. 0.003)"));
            }
        }
        if self.affinity_channels > 0 && self.affinity_rank == 0 {
            return bad("model.affinity_rank must be ≥ 1 when model.affinity_channels > 0".into());
        }
        if self.input_stride == 0 || self.input_stride > 8 {
            return bad(format!("model.input_stride {} must lie in 1..=8 (map cells per input pixel; 1 = 5 cm, 2 = 10 cm)", self.input_stride));
        }
        if self.embed_dim == 0 || self.patch_dim == 0 || self.layers == 0 || self.feed_forward == 0 {
            return bad("model dimensions must be positive".into());
        }
        Ok(())
    }

    /// A freshly initialised model (PyTorch's default initialisation) drawn from seed 0.
    pub fn init(&self, device: &Device) -> GoalPredictor {
        self.init_seeded(0, device)
    }

    /// A freshly initialised model (PyTorch's default initialisation) drawn from `seed`.
    ///
    /// The weights come from our own RNG, not the backend's: burn keeps one process-wide RNG per
    /// backend, so anything else drawing from it at the same time (another fit in the same
    /// process, a test) would otherwise change the initial weights.
    pub fn init_seeded(&self, seed: u64, device: &Device) -> GoalPredictor {
        let rng = &mut ChaCha8Rng::seed_from_u64(seed ^ 0x1A17_5EED);
        let p = self.patch;
        let cin = self.embed_dim + 2;
        let n = self.grid() * self.grid();
        let [c0, c1] = self.decoder_channels;
        let mut up2 = ConvT::init(c1, 1, self.up_strides[1], rng, device);
        if let Some(prior) = self.output_prior {
            up2.bias = Param::from_tensor(Tensor::<1>::from_floats([(prior / (1.0 - prior)).ln() as f32], device));
        }
        let patch_embed = PatchEmbed::init(self.patch_dim, cin, p, rng, device);
        let pos_embed = Param::from_tensor(normal([n, self.patch_dim], 0.02, rng, device));
        let h = Dense::init(self.patch_dim, self.hidden, rng, device);
        let mut gamma = Dense::init(self.embed_dim, self.hidden, rng, device);
        if let Some(b) = self.film_gamma_bias {
            gamma.bias = Param::from_tensor(Tensor::<1>::full([self.hidden], b as f32, device));
        }
        let mut m = GoalPredictor {
            patch_embed,
            pos_embed,
            film: Film { h, gamma, beta: Dense::init(self.embed_dim, self.hidden, rng, device) },
            encoder: Encoder { layers: (0..self.layers).map(|_| EncoderLayer::init(self, rng, device)).collect() },
            decoder: Decoder { conv: Conv::init(c0, self.hidden, 3, rng, device), up1: ConvT::init(c0, c1, self.up_strides[0], rng, device), up2, rooms: None },
            affinity: (self.affinity_channels > 0).then(|| GoalAffinity::init(self, rng, device)),
            patch: p,
            up_strides: self.up_strides,
            gelu: self.activation == "gelu",
        };
        // drawn last, so a model without the head has the same initial weights as before it
        if self.room_head {
            m.decoder.rooms = Some(Conv::init(ROOM_TYPES.len(), c1, 1, rng, device));
        }
        m
    }
}

/// Uniform in `[-a, a)` from `rng`.
fn uniform_in<const D: usize>(shape: [usize; D], a: f64, rng: &mut ChaCha8Rng, device: &Device) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-a..a) as f32).collect();
    Tensor::<1>::from_floats(v.as_slice(), device).reshape(shape)
}

/// PyTorch's default for linear and conv layers: uniform in ±1/√fan_in.
fn uniform<const D: usize>(shape: [usize; D], fan_in: usize, rng: &mut ChaCha8Rng, device: &Device) -> Param<Tensor<D>> {
    Param::from_tensor(uniform_in(shape, 1.0 / (fan_in.max(1) as f64).sqrt(), rng, device))
}

/// Normal(0, std) from `rng` (Box–Muller).
fn normal<const D: usize>(shape: [usize; D], std: f64, rng: &mut ChaCha8Rng, device: &Device) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|_| {
            let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
            let u2: f64 = rng.random();
            (std * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
        })
        .collect();
    Tensor::<1>::from_floats(v.as_slice(), device).reshape(shape)
}

/// A linear layer in PyTorch layout: `weight [out, in]`, `bias [out]`.
#[derive(Module, Debug)]
pub struct Dense {
    pub weight: Param<Tensor<2>>,
    pub bias: Param<Tensor<1>>,
}

impl Dense {
    fn init(n_in: usize, n_out: usize, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        Dense { weight: uniform([n_out, n_in], n_in, rng, device), bias: uniform([n_out], n_in, rng, device) }
    }

    /// `[B, L, in]` → `[B, L, out]`.
    pub fn forward3(&self, x: Tensor<3>) -> Tensor<3> {
        let [b, l, i] = x.dims();
        let out = self.weight.val().dims()[0];
        self.forward2(x.reshape([b * l, i])).reshape([b, l, out])
    }

    /// `[B, in]` → `[B, out]`.
    pub fn forward2(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.weight.val().transpose()) + self.bias.val().unsqueeze::<2>()
    }
}

/// The patch embedding, stored patch-major — `weight [C + 2, P², D]` — so that folding the
/// class table into it is one matmul on a contiguous slice, with no per-step permutation of its
/// ~50 M weights. Checkpoints convert to PyTorch's `[D, C + 2, P, P]` ([`Self::torch_weight`]).
#[derive(Module, Debug)]
pub struct PatchEmbed {
    pub weight: Param<Tensor<3>>,
    pub bias: Param<Tensor<1>>,
}

impl PatchEmbed {
    fn init(out: usize, cin: usize, p: usize, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        PatchEmbed { weight: uniform([cin, p * p, out], cin * p * p, rng, device), bias: uniform([out], cin * p * p, rng, device) }
    }

    /// `[C + 2, P², D]` → PyTorch `[D, C + 2, P, P]`.
    pub fn torch_weight(&self) -> Tensor<4> {
        to_torch_layout(self.weight.val())
    }

    /// PyTorch `[D, C + 2, P, P]` → the stored `[C + 2, P², D]`.
    pub fn from_torch_layout(w: Tensor<4>) -> Tensor<3> {
        let [d, cin, p, q] = w.dims();
        w.reshape([d, cin, p * q]).permute([1, 2, 0])
    }
}

fn to_torch_layout(w: Tensor<3>) -> Tensor<4> {
    let [cin, pp, d] = w.dims();
    let p = (pp as f64).sqrt().round() as usize;
    w.permute([2, 0, 1]).reshape([d, cin, p, p])
}

/// A convolution (`weight [out, in, k, k]`), stride 1 with same padding for k = 3, or stride = k.
#[derive(Module, Debug)]
pub struct Conv {
    pub weight: Param<Tensor<4>>,
    pub bias: Param<Tensor<1>>,
}

impl Conv {
    fn init(out: usize, cin: usize, k: usize, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        Conv { weight: uniform([out, cin, k, k], cin * k * k, rng, device), bias: uniform([out], cin * k * k, rng, device) }
    }
}

/// A transposed convolution, kernel = stride (`weight [in, out, k, k]`, PyTorch layout).
#[derive(Module, Debug)]
pub struct ConvT {
    pub weight: Param<Tensor<4>>,
    pub bias: Param<Tensor<1>>,
}

impl ConvT {
    fn init(cin: usize, out: usize, k: usize, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        // PyTorch computes fan_in of a ConvTranspose weight [in, out, k, k] as out·k·k.
        ConvT { weight: uniform([cin, out, k, k], out * k * k, rng, device), bias: uniform([out], out * k * k, rng, device) }
    }

    /// `[B, in, H, W]` → `[B, out, kH, kW]`.
    pub fn forward(&self, x: Tensor<4>, k: usize) -> Tensor<4> {
        conv_transpose2d(x, self.weight.val(), Some(self.bias.val()), ConvTransposeOptions::new([k, k], [0, 0], [0, 0], [1, 1], 1))
    }
}

/// Layer norm (`weight`, `bias`; eps 1e-5 as PyTorch).
#[derive(Module, Debug)]
pub struct Norm {
    pub weight: Param<Tensor<1>>,
    pub bias: Param<Tensor<1>>,
}

impl Norm {
    fn init(n: usize, device: &Device) -> Self {
        Norm { weight: Param::from_tensor(Tensor::ones([n], device)), bias: Param::from_tensor(Tensor::zeros([n], device)) }
    }

    /// Normalises the last dimension of `[B, L, H]`.
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        let mean = x.clone().mean_dim(2);
        let c = x - mean;
        let var = c.clone().powf_scalar(2.0).mean_dim(2);
        c / (var + 1e-5).sqrt() * self.weight.val().unsqueeze::<3>() + self.bias.val().unsqueeze::<3>()
    }
}

/// FiLM (paper Eq. 4): `F = γ(g) ⊙ h(tokens) + β(g)`.
#[derive(Module, Debug)]
pub struct Film {
    pub h: Dense,
    pub gamma: Dense,
    pub beta: Dense,
}

/// Goal-affinity channels (ours; `model.affinity_channels` = R, `model.affinity_rank` = q).
///
/// For every cell, R scores of its language feature `f` against the goal `g`:
/// `a_r = relu(Σ_{j<q} (U f)_{rq+j} (V g + v)_{rq+j} + α_r f·ĝ + c_r) · explored`, ĝ = g/|g|.
/// Both terms are linear in `f`, so on class weights `S` (f = Σ_k S_k E_k) they are computed
/// per class and mixed per cell — the same numbers as on the language map. The sharpened
/// similarity `α_r f·ĝ + c_r` (α = 10, c_r = −10·θ_r with θ_r from 0.3 to 0.95) fires where the
/// goal, or something its name is close to, is in view; the bilinear part learns which other
/// classes go with the goal. The R channels are patch-embedded (`embed`, P × P, stride P) and
/// added to FiLM's output, so the goal meets each cell's class before the patch is pooled.
#[derive(Module, Debug)]
pub struct GoalAffinity {
    /// `[R·q, C]`, no bias.
    pub u: Param<Tensor<2>>,
    /// `[R·q, C]` + `[R·q]`.
    pub v: Dense,
    /// `[R]`.
    pub alpha: Param<Tensor<1>>,
    /// `[R]`.
    pub c: Param<Tensor<1>>,
    /// PyTorch `Conv2d(R, hidden, P, P)`: `weight [hidden, R, P, P]`, `bias [hidden]`.
    pub embed: Conv,
    pub rank: usize,
}

impl GoalAffinity {
    fn init(cfg: &ModelConfig, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        let (r, q, c) = (cfg.affinity_channels, cfg.affinity_rank, cfg.embed_dim);
        let theta: Vec<f32> = (0..r).map(|i| 0.3 + 0.65 * i as f32 / (r.max(2) - 1) as f32).collect();
        GoalAffinity {
            u: uniform([r * q, c], c, rng, device),
            v: Dense::init(c, r * q, rng, device),
            alpha: Param::from_tensor(Tensor::<1>::full([r], 10.0, device)),
            c: Param::from_tensor(Tensor::<1>::from_floats(theta.iter().map(|t| -10.0 * t).collect::<Vec<_>>().as_slice(), device)),
            embed: Conv::init(cfg.hidden, r, cfg.patch, rng, device),
            rank: q,
        }
    }

    fn channels(&self) -> usize {
        self.alpha.val().dims()[0]
    }

    /// The goal side: `V g + v` `[B, 1, R·q]` and `ĝ` `[B, C, 1]`.
    fn goal_side(&self, goal: Tensor<2>) -> (Tensor<3>, Tensor<3>) {
        let norm = goal.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12); // [B, 1]
        (self.v.forward2(goal.clone()).unsqueeze_dim::<3>(1), (goal / norm).unsqueeze_dim::<3>(2))
    }

    /// Linear scores of features `x [B, L, C]` (L classes or cells) → `[B, L, R]`.
    fn scores(&self, x: Tensor<3>, goal: Tensor<2>) -> Tensor<3> {
        let [b, l, c] = x.dims();
        let (r, q) = (self.channels(), self.rank);
        let (vg, unit) = self.goal_side(goal);
        let ux = x.clone().reshape([b * l, c]).matmul(self.u.val().transpose()).reshape([b, l, r * q]);
        let bilinear = (ux * vg).reshape([b, l, r, q]).sum_dim(3).reshape([b, l, r]);
        bilinear + x.matmul(unit) * self.alpha.val().unsqueeze::<3>()
    }

    /// Per-class scores `[B, K, R]` of a class table `[K, C]`.
    pub fn class_scores(&self, table: Tensor<2>, goal: Tensor<2>) -> Tensor<3> {
        let [k, c] = table.dims();
        let b = goal.dims()[0];
        self.scores(table.unsqueeze::<3>().expand([b, k, c]), goal)
    }

    /// Tokens `[B, n, hidden]` from per-cell linear scores `[B, M, M, R]` (row-major cells) and
    /// the explored plane `[B, M, M]`.
    pub fn embed(&self, scores: Tensor<4>, explored: Tensor<3>, p: usize) -> Tensor<3> {
        let [b, m, _, r] = scores.dims();
        let g = m / p;
        let a = relu(scores + self.c.val().unsqueeze::<4>()) * explored.unsqueeze_dim::<4>(3);
        let patches = a.reshape([b, g, p, g, p, r]).permute([0, 1, 3, 2, 4, 5]).reshape([b * g * g, p * p * r]);
        let hidden = self.embed.weight.val().dims()[0];
        let w = self.embed.weight.val().permute([2, 3, 1, 0]).reshape([p * p * r, hidden]);
        (patches.matmul(w) + self.embed.bias.val().unsqueeze::<2>()).reshape([b, g * g, hidden])
    }

    /// Tokens from a language map `[B, C + 2, M, M]` (obstacle, explored, C features).
    pub fn from_map(&self, map: Tensor<4>, goal: Tensor<2>, p: usize) -> Tensor<3> {
        let [b, cin, m, _] = map.dims();
        let f = map.clone().narrow(1, 2, cin - 2).reshape([b, cin - 2, m * m]).swap_dims(1, 2); // [B, M², C]
        let r = self.channels();
        let explored = map.narrow(1, 1, 1).reshape([b, m, m]);
        self.embed(self.scores(f, goal).reshape([b, m, m, r]), explored, p)
    }

    /// Tokens from dense class weights `[B, K + 2, M, M]` and the class table `[K, C]`.
    pub fn from_weights(&self, weights: Tensor<4>, goal: Tensor<2>, table: Tensor<2>, p: usize) -> Tensor<3> {
        let [b, kin, m, _] = weights.dims();
        let s = weights.clone().narrow(1, 2, kin - 2).reshape([b, kin - 2, m * m]).swap_dims(1, 2); // [B, M², K]
        let r = self.channels();
        let explored = weights.narrow(1, 1, 1).reshape([b, m, m]);
        self.embed(s.matmul(self.class_scores(table, goal)).reshape([b, m, m, r]), explored, p)
    }

    /// Tokens from planes `[B, 2, M, M]` and sparse class weights, the class table `[K, C]`.
    pub fn from_sparse(&self, planes: Tensor<4>, sparse: &SparseClasses, goal: Tensor<2>, table: Tensor<2>, p: usize) -> Tensor<3> {
        use burn::tensor::{Int, TensorData};
        let [b, _, m, _] = planes.dims();
        let k = table.dims()[0];
        let r = self.channels();
        let device = planes.device();
        let explored = planes.narrow(1, 1, 1).reshape([b, m, m]);
        let lin = Tensor::<2>::zeros([b * m * m, r], &device);
        let lin = if sparse.is_empty() {
            lin
        } else {
            let (cell, row) = sparse.cells_and_rows(m, p, k);
            let n = sparse.len();
            let cell = Tensor::<1, Int>::from_data(TensorData::new(cell, [n]), &device);
            let row = Tensor::<1, Int>::from_data(TensorData::new(row, [n]), &device);
            let value = Tensor::<2>::from_data(TensorData::new(sparse.value.clone(), [n, 1]), &device);
            let scores = self.class_scores(table, goal).reshape([b * k, r]);
            lin.select_assign(0, cell, scores.select(0, row) * value, burn::tensor::IndexingUpdateOp::Add)
        };
        self.embed(lin.reshape([b, m, m, r]), explored, p)
    }
}

/// Multi-head self-attention with PyTorch's fused input projection.
#[derive(Module, Debug)]
pub struct SelfAttention {
    /// `[3d, d]`: query, key, value projections stacked.
    pub in_proj_weight: Param<Tensor<2>>,
    pub in_proj_bias: Param<Tensor<1>>,
    pub out_proj: Dense,
}

/// `torch.nn.TransformerEncoderLayer` (post-norm by default).
#[derive(Module, Debug)]
pub struct EncoderLayer {
    pub self_attn: SelfAttention,
    pub linear1: Dense,
    pub linear2: Dense,
    pub norm1: Norm,
    pub norm2: Norm,
    pub dropout: Dropout,
    pub heads: usize,
}

impl EncoderLayer {
    fn init(cfg: &ModelConfig, rng: &mut ChaCha8Rng, device: &Device) -> Self {
        let d = cfg.hidden;
        let a = (6.0 / (d + 3 * d) as f64).sqrt(); // xavier_uniform on [3d, d]
        EncoderLayer {
            self_attn: SelfAttention {
                in_proj_weight: Param::from_tensor(uniform_in([3 * d, d], a, rng, device)),
                in_proj_bias: Param::from_tensor(Tensor::zeros([3 * d], device)),
                out_proj: Dense { weight: uniform([d, d], d, rng, device), bias: Param::from_tensor(Tensor::zeros([d], device)) },
            },
            linear1: Dense::init(d, cfg.feed_forward, rng, device),
            linear2: Dense::init(cfg.feed_forward, d, rng, device),
            norm1: Norm::init(d, device),
            norm2: Norm::init(d, device),
            dropout: DropoutConfig::new(cfg.dropout).init(),
            heads: cfg.heads,
        }
    }

    /// # Shapes
    /// `[B, n, d]` → `[B, n, d]`.
    pub fn forward(&self, x: Tensor<3>, gelu: bool) -> Tensor<3> {
        let [b, n, _] = x.dims();
        let ctx = self.attention(self.qkv(x.clone()), b, n);
        self.finish(x, ctx, gelu)
    }

    /// The fused input projection.
    ///
    /// # Shapes
    /// `[B, n, d]` → `[B·n, 3d]` (q, k, v; heads inside each).
    pub fn qkv(&self, x: Tensor<3>) -> Tensor<2> {
        let [b, n, d] = x.dims();
        let w = self.self_attn.in_proj_weight.val();
        let bias = self.self_attn.in_proj_bias.val();
        x.reshape([b * n, d]).matmul(w.transpose()) + bias.unsqueeze::<2>()
    }

    /// Scaled dot-product attention with dropout on the weights (burn ops; the host kernel
    /// is [`attention`]).
    ///
    /// # Shapes
    /// qkv `[B·n, 3d]` → context `[B, n, d]`.
    fn attention(&self, qkv: Tensor<2>, b: usize, n: usize) -> Tensor<3> {
        let d = qkv.dims()[1] / 3;
        let h = self.heads;
        let hd = d / h;
        let qkv = qkv.reshape([b, n, 3, h, hd]);
        let part = |i: usize| qkv.clone().narrow(2, i, 1).reshape([b, n, h, hd]).swap_dims(1, 2); // [B, h, n, hd]
        let (q, k, v) = (part(0), part(1), part(2));
        let att = softmax(q.matmul(k.swap_dims(2, 3)) * (1.0 / (hd as f64).sqrt()), 3); // [B, h, n, n]
        let att = self.dropout.forward(att);
        att.matmul(v).swap_dims(1, 2).reshape([b, n, d])
    }

    /// Everything after the attention: output projection, residual + norm, feed-forward,
    /// residual + norm.
    ///
    /// # Shapes
    /// x `[B, n, d]`, context `[B, n, d]` → `[B, n, d]`.
    pub fn finish(&self, x: Tensor<3>, ctx: Tensor<3>, gelu: bool) -> Tensor<3> {
        let x = self.norm1.forward(x + self.dropout.forward(self.self_attn.out_proj.forward3(ctx)));
        let inner = self.linear1.forward3(x.clone());
        let inner = if gelu { burn::tensor::activation::gelu(inner) } else { relu(inner) };
        let ff = self.linear2.forward3(self.dropout.forward(inner));
        self.norm2.forward(x + self.dropout.forward(ff))
    }
}

/// The transformer: `layers` encoder layers.
#[derive(Module, Debug)]
pub struct Encoder {
    pub layers: Vec<EncoderLayer>,
}

/// Conv 3×3 + ReLU, ConvT + ReLU, ConvT (the goal logit); with `model.room_head` a 1×1 conv
/// on the features before the last ConvT (the room-type logits, at that coarser grid).
#[derive(Module, Debug)]
pub struct Decoder {
    pub conv: Conv,
    pub up1: ConvT,
    pub up2: ConvT,
    pub rooms: Option<Conv>,
}

/// Sparse class weights of a batch, indexed for [`GoalPredictor::forward_sparse`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SparseClasses {
    /// Token of each entry (= b·n + patch index).
    pub token: Vec<i64>,
    /// Class of each entry.
    pub class: Vec<u32>,
    /// Offset of each entry inside its patch (row·P + col).
    pub offset: Vec<u32>,
    pub value: Vec<f32>,
    /// Patch area P².
    pub patch_area: usize,
}

impl SparseClasses {
    /// Adds entry `(pixel, class, value)` of sample `b` in a crop of side `m` with patch `p`.
    #[inline]
    pub fn push(&mut self, b: usize, pixel: usize, class: usize, value: f32, m: usize, p: usize) {
        let (r, c) = (pixel / m, pixel % m);
        let g = m / p;
        self.patch_area = p * p;
        self.token.push((b * g * g + (r / p) * g + c / p) as i64);
        self.class.push(class as u32);
        self.offset.push(((r % p) * p + c % p) as u32);
        self.value.push(value);
    }

    pub fn len(&self) -> usize {
        self.value.len()
    }

    /// Per entry: its cell in a row-major `[B, M, M]` batch (crop `m`, patch `p`) and its row
    /// `b·K + class` in a `[B·K, ·]` per-sample class array.
    pub fn cells_and_rows(&self, m: usize, p: usize, k: usize) -> (Vec<i64>, Vec<i64>) {
        let g = m / p;
        let n = g * g;
        self.token
            .iter()
            .zip(&self.offset)
            .zip(&self.class)
            .map(|((&t, &o), &c)| {
                let (b, patch) = (t as usize / n, t as usize % n);
                let (row, col) = ((patch / g) * p + o as usize / p, (patch % g) * p + o as usize % p);
                (((b * m + row) * m + col) as i64, (b * k + c as usize) as i64)
            })
            .unzip()
    }

    pub fn is_empty(&self) -> bool {
        self.value.is_empty()
    }

    /// (used classes, token, row into the folded rows of the used classes, value).
    fn tensors(&self, device: &Device) -> (Tensor<1, burn::tensor::Int>, Tensor<1, burn::tensor::Int>, Tensor<1, burn::tensor::Int>, Tensor<2>) {
        use burn::tensor::{Int, TensorData};
        let mut used: Vec<u32> = self.class.clone();
        used.sort_unstable();
        used.dedup();
        let mut slot = vec![0u32; used.last().map(|&c| c as usize + 1).unwrap_or(0)];
        for (i, &c) in used.iter().enumerate() {
            slot[c as usize] = i as u32;
        }
        let rows: Vec<i64> = self.class.iter().zip(&self.offset).map(|(&c, &o)| (slot[c as usize] as usize * self.patch_area + o as usize) as i64).collect();
        let n = self.len();
        (
            Tensor::<1, Int>::from_data(TensorData::new(used.iter().map(|&c| c as i64).collect::<Vec<_>>(), [used.len()]), device),
            Tensor::<1, Int>::from_data(TensorData::new(self.token.clone(), [n]), device),
            Tensor::<1, Int>::from_data(TensorData::new(rows, [n]), device),
            Tensor::<2>::from_data(TensorData::new(self.value.clone(), [n, 1]), device),
        )
    }
}

/// The goal predictor.
#[derive(Module, Debug)]
pub struct GoalPredictor {
    pub patch_embed: PatchEmbed,
    pub pos_embed: Param<Tensor<2>>,
    pub film: Film,
    pub encoder: Encoder,
    pub decoder: Decoder,
    /// `model.affinity_channels > 0` only.
    pub affinity: Option<GoalAffinity>,
    pub patch: usize,
    pub up_strides: [usize; 2],
    pub gelu: bool,
}

impl GoalPredictor {
    /// Logits from a `(C + 2)`-channel map (language or vision map).
    ///
    /// # Shapes
    /// map `[B, C + 2, M, M]`, goal `[B, C]` → logits `[B, 1, M, M]`.
    pub fn forward(&self, map: Tensor<4>, goal: Tensor<2>) -> Tensor<4> {
        let affinity = self.affinity.as_ref().map(|a| a.from_map(map.clone(), goal.clone(), self.patch));
        let tokens = conv2d(map, self.patch_embed.torch_weight(), Some(self.patch_embed.bias.val()), ConvOptions::new([self.patch; 2], [0, 0], [1, 1], 1));
        self.from_patches(tokens, goal, affinity)
    }

    /// The training fast path: logits from class weights `S` (obstacle, explored, K class
    /// weights) with the class-embedding table folded into the patch weights (`W' = W·E`).
    /// Gradients reach the full `W`.
    ///
    /// # Shapes
    /// weights `[B, K + 2, M, M]`, goal `[B, C]`, table `[K, C]` → logits `[B, 1, M, M]`.
    pub fn forward_folded(&self, weights: Tensor<4>, goal: Tensor<2>, table: Tensor<2>) -> Tensor<4> {
        let w = self.patch_embed.weight.val(); // [C + 2, P², D]
        let [cin, pp, d] = w.dims();
        let c = cin - 2;
        let k = table.dims()[0];
        let folded = table.clone().matmul(w.clone().narrow(0, 2, c).reshape([c, pp * d])).reshape([k, pp, d]); // [K, P², D]
        let w2 = to_torch_layout(Tensor::cat(vec![w.narrow(0, 0, 2), folded], 0)); // [D, K + 2, P, P]
        let affinity = self.affinity.as_ref().map(|a| a.from_weights(weights.clone(), goal.clone(), table, self.patch));
        let tokens = conv2d(weights, w2, Some(self.patch_embed.bias.val()), ConvOptions::new([self.patch; 2], [0, 0], [1, 1], 1));
        self.from_patches(tokens, goal, affinity)
    }

    /// The sparse fast path: most cells hold one class, so the patch embedding of the class
    /// weights is a gather of folded weight rows scattered into their tokens. Obstacle and
    /// explored stay dense (two channels). Equal to [`Self::forward_folded`].
    ///
    /// # Shapes
    /// planes `[B, 2, M, M]`; entries (E of them): `token [E]` (= b·n + patch index),
    /// `row [E]` (= class·P² + offset in the patch), `value [E, 1]`; goal `[B, C]`;
    /// table `[K, C]` → logits `[B, 1, M, M]`.
    pub fn forward_sparse(&self, planes: Tensor<4>, sparse: &SparseClasses, goal: Tensor<2>, table: Tensor<2>) -> Tensor<4> {
        let (tokens, affinity) = self.sparse_patches(planes, sparse, goal.clone(), table);
        self.from_patches(tokens, goal, affinity)
    }

    /// [`Self::forward_sparse`] with the room-type logits of [`Self::decode_heads`].
    ///
    /// # Shapes
    /// as [`Self::forward_sparse`] → goal logits `[B, 1, M, M]`, room-type logits `[B, R, M, M]`.
    pub fn forward_sparse_heads(&self, planes: Tensor<4>, sparse: &SparseClasses, goal: Tensor<2>, table: Tensor<2>) -> (Tensor<4>, Option<Tensor<4>>) {
        let (tokens, affinity) = self.sparse_patches(planes, sparse, goal.clone(), table);
        self.heads_from_patches(tokens, goal, affinity)
    }

    /// The sparse path's patch embeddings `[B, D, M/P, M/P]` (bias included) and affinity tokens.
    fn sparse_patches(&self, planes: Tensor<4>, sparse: &SparseClasses, goal: Tensor<2>, table: Tensor<2>) -> (Tensor<4>, Option<Tensor<3>>) {
        let w = self.patch_embed.weight.val(); // [C + 2, P², D]
        let [cin, pp, d] = w.dims();
        let p = self.patch;
        let c = cin - 2;
        let [b, _, m, _] = planes.dims();
        let g = m / p;
        let affinity = self.affinity_tokens(planes.clone(), sparse, goal, table.clone());
        let dense = conv2d(planes, to_torch_layout(w.clone().narrow(0, 0, 2)), Some(self.patch_embed.bias.val()), ConvOptions::new([p, p], [0, 0], [1, 1], 1)); // [B, D, g, g]
        let device = dense.device();
        let tokens = if sparse.is_empty() {
            Tensor::<2>::zeros([b * g * g, d], &device)
        } else {
            // Fold only the classes this batch uses: [K', C] × [C, P²·D] → one row per
            // (class, offset in the patch).
            let (used, tok, row, val) = sparse.tensors(&device);
            let k = used.dims()[0];
            let folded = table.select(0, used).matmul(w.narrow(0, 2, c).reshape([c, pp * d])).reshape([k * pp, d]); // [K'·P², D]
            let gathered = folded.select(0, row) * val; // [E, D]
            Tensor::<2>::zeros([b * g * g, d], &device).select_assign(0, tok, gathered, burn::tensor::IndexingUpdateOp::Add)
        };
        (tokens.reshape([b, g * g, d]).swap_dims(1, 2).reshape([b, d, g, g]) + dense, affinity)
    }

    /// The goal-affinity tokens `[B, n, hidden]` of a sparse batch (`None` without
    /// `model.affinity_channels`), for [`Self::forward_tokens`] and the host kernels.
    ///
    /// # Shapes
    /// planes `[B, 2, M, M]`, goal `[B, C]`, table `[K, C]` → `[B, n, hidden]`.
    pub fn affinity_tokens(&self, planes: Tensor<4>, sparse: &SparseClasses, goal: Tensor<2>, table: Tensor<2>) -> Option<Tensor<3>> {
        self.affinity.as_ref().map(|a| a.from_sparse(planes, sparse, goal, table, self.patch))
    }

    /// Logits from patch embeddings computed outside the model (the training kernel,
    /// [`patch_kernel::PatchKernel`]): adds the patch-embedding bias and continues as
    /// [`Self::forward`].
    ///
    /// # Shapes
    /// tokens `[B, n, D]` (n = (M/P)², row-major patches, no bias), goal `[B, C]`, the
    /// [`Self::affinity_tokens`] `[B, n, hidden]` when the model has them → logits `[B, 1, M, M]`.
    pub fn forward_tokens(&self, tokens: Tensor<3>, goal: Tensor<2>, affinity: Option<Tensor<3>>) -> Tensor<4> {
        let [b, n, _] = tokens.dims();
        let g = (n as f64).sqrt().round() as usize;
        self.from_tokens(tokens + self.patch_embed.bias.val().unsqueeze::<3>(), goal, affinity, [b, g, g])
    }

    /// The patch-embedding weight `[C + 2, P², D]` as a host vector (for the training kernel).
    pub fn patch_weight_host(&self) -> Vec<f32> {
        self.patch_embed.weight.val().to_data().convert::<f32>().try_to_vec::<f32>().expect("f32 data")
    }

    /// Replaces the patch-embedding weight (`[C + 2, P², D]` values), keeping the parameter id.
    pub fn with_patch_weight(mut self, weight: Vec<f32>) -> Self {
        let w = self.patch_embed.weight.val();
        let (dims, device) = (w.dims(), w.device());
        let id = self.patch_embed.weight.id;
        self.patch_embed.weight = Param::initialized(id, Tensor::<3>::from_data(burn::tensor::TensorData::new(weight, dims), &device).require_grad());
        self
    }

    /// # Shapes
    /// tokens `[B, D, h, h]`, goal `[B, C]` → `[B, 1, h·P, h·P]`.
    fn from_patches(&self, tokens: Tensor<4>, goal: Tensor<2>, affinity: Option<Tensor<3>>) -> Tensor<4> {
        let [b, d, gh, gw] = tokens.dims();
        self.from_tokens(tokens.reshape([b, d, gh * gw]).swap_dims(1, 2), goal, affinity, [b, gh, gw])
    }

    /// [`Self::from_patches`] with the room-type logits.
    fn heads_from_patches(&self, tokens: Tensor<4>, goal: Tensor<2>, affinity: Option<Tensor<3>>) -> (Tensor<4>, Option<Tensor<4>>) {
        let [b, d, gh, gw] = tokens.dims();
        let z = self.encode(tokens.reshape([b, d, gh * gw]).swap_dims(1, 2), goal, affinity);
        self.decode_heads(z, [b, gh, gw])
    }

    /// # Shapes
    /// tokens `[B, n, D]` (with bias), goal `[B, C]` → `[B, 1, h·P, w·P]`.
    fn from_tokens(&self, tokens: Tensor<3>, goal: Tensor<2>, affinity: Option<Tensor<3>>, [b, gh, gw]: [usize; 3]) -> Tensor<4> {
        self.decode(self.encode(tokens, goal, affinity), [b, gh, gw])
    }

    /// FiLM and the transformer: tokens `[B, n, D]` (with bias) → `[B, n, d']`.
    fn encode(&self, tokens: Tensor<3>, goal: Tensor<2>, affinity: Option<Tensor<3>>) -> Tensor<3> {
        let mut z = self.condition(tokens, goal, affinity);
        for layer in &self.encoder.layers {
            z = layer.forward(z, self.gelu);
        }
        z
    }

    /// Positional embedding and FiLM (Eq. 4), plus the goal-affinity tokens when given.
    ///
    /// # Shapes
    /// tokens `[B, n, D]` (with bias), goal `[B, C]`, affinity `[B, n, d']` → `[B, n, d']`.
    pub fn condition(&self, tokens: Tensor<3>, goal: Tensor<2>, affinity: Option<Tensor<3>>) -> Tensor<3> {
        let t = tokens + self.pos_embed.val().unsqueeze::<3>(); // [B, n, D]
        let h = self.film.h.forward3(t); // [B, n, d']
        let gamma = self.film.gamma.forward2(goal.clone()).unsqueeze_dim::<3>(1); // [B, 1, d']
        let beta = self.film.beta.forward2(goal).unsqueeze_dim::<3>(1);
        match affinity {
            Some(a) => gamma * h + beta + a,
            None => gamma * h + beta,
        }
    }

    /// The decoder.
    ///
    /// # Shapes
    /// z `[B, n, d']` (n = h·w) → logits `[B, 1, h·P, w·P]`.
    pub fn decode(&self, z: Tensor<3>, dims: [usize; 3]) -> Tensor<4> {
        self.decoder.up2.forward(self.decode_features(z, dims), self.up_strides[1])
    }

    /// The decoder with the room-type head ([`ModelConfig::room_head`]; `None` without it).
    ///
    /// # Shapes
    /// z `[B, n, d']` (n = h·w) → goal logits `[B, 1, h·P, w·P]`, room-type logits
    /// `[B, R, h·P/k, w·P/k]` (R = [`ROOM_TYPES`], k = `up_strides[1]`).
    pub fn decode_heads(&self, z: Tensor<3>, dims: [usize; 3]) -> (Tensor<4>, Option<Tensor<4>>) {
        let f = self.decode_features(z, dims);
        let rooms = self.decoder.rooms.as_ref().map(|r| conv2d(f.clone(), r.weight.val(), Some(r.bias.val()), ConvOptions::new([1, 1], [0, 0], [1, 1], 1)));
        (self.decoder.up2.forward(f, self.up_strides[1]), rooms)
    }

    /// Conv and the first transposed conv: `[B, n, d']` → `[B, c1, h·P/k2, w·P/k2]`.
    fn decode_features(&self, z: Tensor<3>, [b, gh, gw]: [usize; 3]) -> Tensor<4> {
        let hidden = z.dims()[2];
        let z = z.swap_dims(1, 2).reshape([b, hidden, gh, gw]); // [B, d', h, h]
        let z = relu(conv2d(z, self.decoder.conv.weight.val(), Some(self.decoder.conv.bias.val()), ConvOptions::new([1, 1], [1, 1], [1, 1], 1)));
        relu(self.decoder.up1.forward(z, self.up_strides[0]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat(m: &GoalPredictor) -> Vec<f32> {
        let mut v = m.pos_embed.val().into_data().try_to_vec::<f32>().unwrap();
        v.extend(m.encoder.layers[0].self_attn.in_proj_weight.val().into_data().try_to_vec::<f32>().unwrap());
        v.extend(m.decoder.up2.weight.val().into_data().try_to_vec::<f32>().unwrap());
        v
    }

    /// The room head: drawn after every other weight (a model without it starts as before),
    /// logits `[B, R, M/k, M/k]` beside unchanged goal logits, and it round-trips through a
    /// checkpoint; a checkpoint without it does not load into a model that has one.
    #[test]
    fn the_room_head_is_an_extra_output_that_leaves_the_goal_path_alone() {
        let cfg = ModelConfig { patch_dim: 16, hidden: 8, heads: 2, feed_forward: 16, crop: 64, decoder_channels: [8, 4], dropout: 0.0, ..Default::default() };
        let head = ModelConfig { room_head: true, ..cfg.clone() };
        let device = Device::flex();
        let (a, b) = (cfg.init_seeded(3, &device), head.init_seeded(3, &device));
        assert_eq!(flat(&a), flat(&b));
        assert!(a.decoder.rooms.is_none());
        let map = Tensor::<4>::random([2, cfg.embed_dim + 2, 64, 64], burn::tensor::Distribution::Default, &device);
        let goal = Tensor::<2>::random([2, cfg.embed_dim], burn::tensor::Distribution::Default, &device);
        let plain = a.forward(map.clone(), goal.clone());
        let tokens = conv2d(map, b.patch_embed.torch_weight(), Some(b.patch_embed.bias.val()), ConvOptions::new([16; 2], [0, 0], [1, 1], 1));
        let (goal_logits, rooms) = b.heads_from_patches(tokens, goal, None);
        assert_eq!(goal_logits.dims(), [2, 1, 64, 64]);
        let diff: f32 = (goal_logits - plain).abs().max().into_scalar();
        assert!(diff < 1e-5, "goal logits changed by {diff}");
        assert_eq!(rooms.expect("a room head").dims(), [2, ROOM_TYPES.len(), 16, 16]);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.safetensors");
        checkpoint::save(&b, &path).unwrap();
        let back = checkpoint::load(&path, &head, &device).unwrap();
        let w = |m: &GoalPredictor| m.decoder.rooms.as_ref().unwrap().weight.val().into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(w(&back), w(&b));
        checkpoint::save(&a, &path).unwrap();
        let e = checkpoint::load(&path, &head, &device).unwrap_err().to_string();
        assert!(e.contains("decoder.rooms.weight"), "{e}");
    }

    #[test]
    fn initial_weights_depend_on_the_seed_only_not_on_the_backend_rng() {
        let cfg = ModelConfig { patch_dim: 16, hidden: 8, heads: 2, feed_forward: 16, crop: 64, decoder_channels: [8, 4], ..Default::default() };
        let device = Device::flex();
        let _rng = BACKEND_RNG.lock().unwrap_or_else(|p| p.into_inner());
        device.seed(1);
        let a = flat(&cfg.init_seeded(7, &device));
        device.seed(2);
        let _ = Tensor::<1>::random([100], burn::tensor::Distribution::Default, &device); // someone else draws
        let b = flat(&cfg.init_seeded(7, &device));
        assert_eq!(a, b);
        assert_ne!(a, flat(&cfg.init_seeded(8, &device)));
        // the position embedding is N(0, 0.02) as in the reference
        let pos = cfg.init_seeded(7, &device).pos_embed.val().into_data().try_to_vec::<f32>().unwrap();
        let mean = pos.iter().sum::<f32>() / pos.len() as f32;
        let std = (pos.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / pos.len() as f32).sqrt();
        assert!(mean.abs() < 0.003 && (std - 0.02).abs() < 0.002, "mean {mean} std {std}");
    }

    #[test]
    fn output_prior_sets_the_initial_goal_probability() {
        let cfg = ModelConfig { patch_dim: 16, hidden: 8, heads: 2, feed_forward: 16, crop: 64, decoder_channels: [8, 4], output_prior: Some(0.01), ..Default::default() };
        cfg.validate().unwrap();
        let m = cfg.init_seeded(3, &Device::flex());
        let b = m.decoder.up2.bias.val().into_data().try_to_vec::<f32>().unwrap();
        assert!((1.0 / (1.0 + (-b[0]).exp()) - 0.01).abs() < 1e-6, "{b:?}");
        let e = ModelConfig { output_prior: Some(1.0), ..cfg }.validate().unwrap_err().to_string();
        assert!(e.contains("model.output_prior"), "{e}");
    }
}
