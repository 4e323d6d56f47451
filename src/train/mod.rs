//! `ovexp-train fit`: text-only training of the goal predictor on language maps built on the fly
//! from the factory's categorical maps (folded fast path), with BCE, AdamW and a cosine schedule
//! (paper Sec. 3.4, 4.2).

pub mod curves;
pub mod data;
pub mod export;

use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;
use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::activation::log_sigmoid;
use burn::tensor::{Device, Tensor, TensorData};
use rand::{SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::embed::EmbeddingTable;
use crate::model::patch_kernel::{AdamW, PatchKernel, PatchPlan};
use crate::model::{GoalPredictor, ModelConfig, checkpoint};
use crate::store::{Dataset, SampleRef};
use crate::vocab::Vocabulary;
use crate::{Error, Result};
use data::{AugmentConfig, GoalChoice, TargetKind, prepare};

/// Optimisation settings. Defaults are the paper's (Sec. 4.2): AdamW lr 1e-4, weight decay
/// 1e-4, cosine decay, 20 epochs, batch 8.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimConfig {
    pub epochs: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub min_lr: f64,
    pub weight_decay: f64,
    pub warmup_steps: usize,
    /// Gradient-norm clipping (none by default).
    pub grad_clip: Option<f64>,
    /// BCE `pos_weight` (none by default, as PEANUT).
    pub pos_weight: Option<f64>,
    pub seed: u64,
    /// Diagnosis: train on the first `n` batches only, the same samples, goals and
    /// augmentation draws every epoch (a model that cannot drive the loss of one batch far
    /// below the base rate has a broken model/optimiser path). No validation is run. Off by
    /// default.
    pub overfit_batches: Option<usize>,
    /// Also validate every this many steps (a line of `metrics.jsonl` each), for learning
    /// curves finer than an epoch. Off by default (validation at every epoch's end).
    pub eval_every: Option<usize>,
    /// Weight of the room-type head's cross-entropy (`model.room_head` only; ours): the loss
    /// minimised is BCE + `room_loss` × CE over the pixels with a room-type label. The
    /// reported train loss is the BCE alone. 0.1 puts the head's gradient within a few times
    /// the goal's (the CE's gradient reaches every pixel in a room, the BCE's mostly the ~1 %
    /// that are targets); fixed before any run.
    pub room_loss: f64,
}

impl Default for OptimConfig {
    fn default() -> Self {
        OptimConfig {
            epochs: 20,
            batch_size: 8,
            lr: 1e-4,
            min_lr: 0.0,
            weight_decay: 1e-4,
            warmup_steps: 0,
            grad_clip: None,
            pos_weight: None,
            seed: 0,
            overfit_batches: None,
            eval_every: None,
            room_loss: 0.1,
        }
    }
}

/// What the model is trained on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// Dataset folder from `ovexp-data generate`.
    pub dir: PathBuf,
    /// Embedding table (default: the shipped MiniLM table).
    pub table: PathBuf,
    pub target: TargetKind,
    /// Which categories goals are drawn from (`any`, PEANUT's; `not_in_view`).
    pub goals: GoalChoice,
    /// Goal split removed from inputs (they become `other`) and goals — the open-vocabulary
    /// setting (e.g. `objectnav6`).
    pub exclude: Option<String>,
    /// Probability that a sample's input shows its goal's cells as `other` (ours; 0 = off,
    /// PEANUT's). Unseen goals are never labelled on a map, so at test time their visible cells
    /// are `other`; hiding a training goal the same way makes the model find it from the
    /// categories around it instead of from its own label. The target is unchanged.
    pub hide_goal: f64,
    /// Gaussian noise added to each training sample's goal embedding, as its expected norm
    /// relative to the embedding's (per dimension `σ/√C`), the sum rescaled to the embedding's
    /// norm (ours; 0 = off). Text-only training (CapDec's noise injection): the model learns a
    /// smooth function of the goal embedding rather than the ~90 training points, which is what an
    /// unseen goal's embedding needs.
    pub goal_noise: f64,
    /// Radius (m) the goal's target cells are widened by, unexplored cells only (ours; 0 =
    /// off, PEANUT's): the target becomes the unexplored space near the goal, where a long-term
    /// goal puts the agent within reach of it (the success distance is 1 m), instead of the
    /// object's own cells alone.
    pub target_radius: f64,
    /// Target value (0 = off, ours) given to the unexplored floor of the rooms that hold the
    /// goal's target cells, which keep their own values where higher: the target becomes the
    /// goal's room, what pays in closed loop (README, "Room oracles"). The rooms come from the
    /// scenes' floor regions ([`crate::scene::RegionGrid`]), loaded when training starts.
    pub target_room: f64,
    pub augment: AugmentConfig,
}

impl Default for DataConfig {
    fn default() -> Self {
        DataConfig {
            dir: PathBuf::from("datasets/synth/maps"),
            table: PathBuf::from("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors"),
            target: TargetKind::Final,
            goals: GoalChoice::Any,
            exclude: None,
            hide_goal: 0.0,
            goal_noise: 0.0,
            target_radius: 0.0,
            target_room: 0.0,
            augment: AugmentConfig::default(),
        }
    }
}

/// A training config file (TOML): `[data]`, `[model]`, `[optim]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    pub data: DataConfig,
    pub model: ModelConfig,
    pub optim: OptimConfig,
}

impl TrainConfig {
    /// Parses a TOML config, naming the file in errors.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::io::read_text(path)?;
        toml::from_str(&text).map_err(|e| Error::format(path, format!("not a valid training config: {e}")))
    }
}

/// Parameter ids in module order (the optimizer's state is keyed by them).
struct IdCollector(Vec<u64>);
impl burn::module::ModuleVisitor for IdCollector {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        self.0.push(param.id.val());
    }
}

/// Gives parameters the ids recorded in a resume state, in module order.
struct IdSetter(std::vec::IntoIter<u64>);
impl burn::module::ModuleMapper for IdSetter {
    fn map_float<const D: usize>(&mut self, mut param: burn::module::Param<Tensor<D>>) -> burn::module::Param<Tensor<D>> {
        if let Some(id) = self.0.next() {
            param.id = burn::module::ParamId::from(id);
        }
        param
    }
}

/// `out/resume/state.json`: where an interrupted run continues from (an epoch boundary).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct ResumeState {
    /// Epochs completed.
    epochs_done: usize,
    step: usize,
    best: f64,
    first_loss: f64,
    samples: usize,
    /// Parameter ids in module order, so the saved optimizer state matches the reloaded model.
    param_ids: Vec<u64>,
    config: serde_json::Value,
    /// AdamW steps of the host patch-embedding kernel (its moments are in `patch_adam.safetensors`).
    #[serde(default)]
    patch_kernel_time: Option<i32>,
    /// The folder under `resume/` holding this state's model and optimizer (`epoch-NNN`; empty:
    /// `resume/` itself, as written before 0.1). `state.json` is written last, so a run killed
    /// while saving resumes from the previous, complete state.
    #[serde(default)]
    dir: String,
}

/// `fit` options from the command line.
#[derive(Debug, Clone)]
pub struct FitJob {
    pub config: TrainConfig,
    pub out: PathBuf,
    pub max_steps: Option<usize>,
    pub progress: bool,
    /// Continue from `out/resume/` (model, optimizer, schedule and data order of the last
    /// completed epoch); the result equals an uninterrupted run.
    pub resume: bool,
    /// Remove the run already in `out` ([`RUN_FILES`]) before training. Without it (and
    /// without `resume`), an `out` that holds a run is refused: its old `epoch-*` checkpoints
    /// would otherwise sit beside the new run's and be scored as this run's.
    pub overwrite: bool,
    /// Backend: `flex` (default, burn's pure-Rust CPU backend), `ndarray` (burn-ndarray), or
    /// `wgpu` (GPU; needs the `wgpu` cargo feature).
    pub device: String,
}

/// The burn device for a backend name (without autodiff).
pub fn pick_device(name: &str) -> Result<Device> {
    match name {
        "flex" | "cpu" => Ok(Device::flex()),
        #[allow(deprecated)]
        "ndarray" => Ok(Device::ndarray()),
        #[cfg(feature = "wgpu")]
        "wgpu" | "gpu" => Ok(Device::wgpu(Default::default())),
        #[cfg(not(feature = "wgpu"))]
        "wgpu" | "gpu" => Err(Error::Config("this build has no GPU backend; rebuild with `cargo build --release --features wgpu`".into())),
        other => Err(Error::Config(format!("unknown device {other:?}; use flex, ndarray or wgpu"))),
    }
}

/// What a run did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FitReport {
    pub steps: usize,
    pub samples: usize,
    pub seconds: f64,
    pub first_loss: f64,
    pub last_loss: f64,
    pub best_val_loss: Option<f64>,
    /// The loss of the best constant prediction (the base rate ȳ of the last epoch's targets:
    /// `−ȳ ln ȳ − (1 − ȳ) ln(1 − ȳ)`). A loss near it means nothing beyond the rate was learnt.
    pub base_rate_loss: f64,
    /// The lowest loss any prediction reaches on the last epoch's targets: their mean entropy
    /// (targets are soft confidences, so it is not 0). Learning is the gap below the base rate.
    pub floor_loss: f64,
}

/// Binary entropy of a soft target `y`: the least BCE a prediction can reach on it.
fn entropy(y: f64) -> f64 {
    if y <= 0.0 || y >= 1.0 { 0.0 } else { -(y * y.ln() + (1.0 - y) * (1.0 - y).ln()) }
}

/// BCE of the best constant prediction for targets of mean `y`: the entropy of the base rate.
pub fn base_rate_loss(y: f64) -> f64 {
    entropy(y)
}

/// One epoch's metrics (a line of `metrics.jsonl`).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct EpochMetrics {
    epoch: usize,
    step: usize,
    train_loss: f64,
    /// [`base_rate_loss`] of the epoch's training targets.
    #[serde(default)]
    train_base_rate_loss: Option<f64>,
    /// The least loss reachable on them (their mean entropy).
    #[serde(default)]
    train_floor_loss: Option<f64>,
    val_loss: Option<f64>,
    /// Mean average precision of the validation predictions over the cells unexplored at
    /// input time (all cells for the `visible_*` copy tasks), samples with a target only.
    #[serde(default)]
    val_ap: Option<f64>,
    /// The AP a random ranking of the same cells expects (the fraction that are targets).
    #[serde(default)]
    val_chance_ap: Option<f64>,
    /// `model.room_head`: the share of labelled pixels unexplored at input time whose room type
    /// the head ranks first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    val_room_accuracy: Option<f64>,
    /// The most common room type's share of the same pixels (what naming it everywhere scores).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    val_room_majority: Option<f64>,
    lr: f64,
    samples_per_s: f64,
    seconds: f64,
}

/// Running sums of an epoch's training targets: their base-rate and floor losses.
#[derive(Debug, Clone, Copy, Default)]
struct TargetStats {
    sum: f64,
    entropy: f64,
    cells: usize,
}

impl TargetStats {
    fn add(&mut self, target: &[f32]) {
        self.sum += target.iter().map(|&v| v as f64).sum::<f64>();
        self.entropy += target.iter().filter(|&&v| v > 0.0 && v < 1.0).map(|&v| entropy(v as f64)).sum::<f64>();
        self.cells += target.len();
    }

    fn base_rate_loss(&self) -> f64 {
        base_rate_loss(self.sum / self.cells.max(1) as f64)
    }

    fn floor_loss(&self) -> f64 {
        self.entropy / self.cells.max(1) as f64
    }
}

/// Cosine decay with linear warm-up.
pub fn learning_rate(o: &OptimConfig, step: usize, total: usize) -> f64 {
    if step < o.warmup_steps {
        return o.lr * (step + 1) as f64 / o.warmup_steps as f64;
    }
    let t = (step - o.warmup_steps) as f64 / (total.saturating_sub(o.warmup_steps)).max(1) as f64;
    o.min_lr + 0.5 * (o.lr - o.min_lr) * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos())
}

/// The centre pixel of every `k × k` block of `n` planes `[c, c]`: `[n, c/k, c/k]`.
fn block_centres<T: Copy>(v: &[T], n: usize, c: usize, k: usize) -> Vec<T> {
    let side = c / k;
    let mut out = Vec::with_capacity(n * side * side);
    for b in 0..n {
        for r in 0..side {
            for col in 0..side {
                out.push(v[b * c * c + (r * k + k / 2) * c + col * k + k / 2]);
            }
        }
    }
    out
}

/// Cross-entropy of room-type logits `[B, R, h, w]` against one-hot targets `[B, R, h, w]`
/// (all-zero where a pixel has no label), mean over the `count` labelled pixels.
pub fn room_cross_entropy(logits: Tensor<4>, onehot: Tensor<4>, count: usize) -> Tensor<1> {
    (burn::tensor::activation::log_softmax(logits, 1) * onehot).sum().neg() / count.max(1) as f32
}

/// The step's objective and its reported loss (the goal's BCE): BCE + `weight` × the room
/// head's cross-entropy when the model has a head and the batch labels.
fn objective(goal: Tensor<4>, rooms: Option<Tensor<4>>, y: Tensor<4>, targets: Option<(Tensor<4>, usize)>, pos_weight: Option<f64>, weight: f64) -> (Tensor<1>, Tensor<1>) {
    let bce = bce_with_logits(goal, y, pos_weight);
    match (rooms, targets) {
        (Some(logits), Some((onehot, count))) if weight > 0.0 && count > 0 => (bce.clone() + room_cross_entropy(logits, onehot, count) * weight as f32, bce),
        _ => (bce.clone(), bce),
    }
}

/// BCE with logits on float targets, mean over cells; optional `pos_weight`.
pub fn bce_with_logits(logits: Tensor<4>, target: Tensor<4>, pos_weight: Option<f64>) -> Tensor<1> {
    let neg_log_sig = log_sigmoid(logits.clone()).neg(); // softplus(−x)
    let l = match pos_weight {
        None => (target.clone().neg() + 1.0) * logits + neg_log_sig,
        Some(p) => (target.clone().neg() + 1.0) * logits + (target * (p - 1.0) + 1.0) * neg_log_sig,
    };
    l.mean()
}

struct Batch {
    planes: Vec<f32>,
    sparse: crate::model::SparseClasses,
    /// The kernel's grouping of `planes` + `sparse` (CPU backends), built on the loader thread.
    plan: Option<PatchPlan>,
    target: Vec<f32>,
    goal: Vec<f32>,
    /// Room-type labels `[B, c, c]` ([`data::Prepared::rooms`]; 0 where none; empty unless
    /// `model.room_head`).
    rooms: Vec<u8>,
    n: usize,
}

impl Batch {
    /// The room-type targets at the room head's grid (every `k`-th pixel of the crop, the
    /// centre of each `k × k` block): one-hot `[B, R, c/k, c/k]` (zero where a pixel has no
    /// label) and the count of labelled pixels; `None` without labels.
    fn room_targets(&self, crop: usize, k: usize, device: &Device) -> Option<(Tensor<4>, usize)> {
        let r = crate::model::ROOM_TYPES.len();
        if self.rooms.len() != self.n * crop * crop {
            return None;
        }
        let labels = block_centres(&self.rooms, self.n, crop, k);
        let (side, plane) = (crop / k, (crop / k) * (crop / k));
        let mut onehot = vec![0f32; self.n * r * plane];
        let mut count = 0;
        for (i, &l) in labels.iter().enumerate() {
            if l > 0 {
                let (b, px) = (i / plane, i % plane);
                onehot[(b * r + l as usize - 1) * plane + px] = 1.0;
                count += 1;
            }
        }
        Some((Tensor::<4>::from_data(TensorData::new(onehot, [self.n, r, side, side]), device), count))
    }

    /// Planes `[B, 2, c, c]`, targets `[B, 1, c, c]` and goals `[B, C]` on `device`.
    fn tensors(&mut self, crop: usize, embed_dim: usize, device: &Device) -> (Tensor<4>, Tensor<4>, Tensor<2>) {
        let n = self.n;
        (
            Tensor::<4>::from_data(TensorData::new(std::mem::take(&mut self.planes), [n, 2, crop, crop]), device),
            Tensor::<4>::from_data(TensorData::new(std::mem::take(&mut self.target), [n, 1, crop, crop]), device),
            Tensor::<2>::from_data(TensorData::new(std::mem::take(&mut self.goal), [n, embed_dim]), device),
        )
    }
}

/// Checks a config against its data before any training, naming what is wrong.
pub fn validate(cfg: &TrainConfig, ds: &Dataset, table: &EmbeddingTable, vocab: &Vocabulary) -> Result<data::SampleSetup> {
    cfg.model.validate()?;
    let m = ds.manifest.config.get("map").and_then(|v| v.get("size")).and_then(|v| v.as_u64()).unwrap_or(0) as usize;
    if cfg.model.window() > m {
        return Err(Error::Config(format!("model.crop × model.input_stride ({} × {}) is larger than the dataset's maps ({m})", cfg.model.crop, cfg.model.input_stride)));
    }
    if table.dim != cfg.model.embed_dim {
        return Err(Error::Config(format!(
            "model.embed_dim is {} but the table {} holds {}-d embeddings from {}; set model.embed_dim = {}",
            cfg.model.embed_dim,
            cfg.data.table.display(),
            table.dim,
            table.encoder,
            table.dim
        )));
    }
    for name in ds.manifest.vocab.categories.iter().chain([&ds.manifest.vocab.other]) {
        table.get(name)?;
    }
    if cfg.optim.batch_size == 0 || cfg.optim.epochs == 0 || !(cfg.optim.lr > 0.0 && cfg.optim.lr <= 1.0) {
        return Err(Error::Config("optim.batch_size and optim.epochs must be ≥ 1 and optim.lr in (0, 1]".into()));
    }
    if cfg.data.goals == GoalChoice::NotInView && cfg.data.target.is_visible() {
        return Err(Error::Config(format!(
            "data.goals = \"not_in_view\" leaves nothing to copy for data.target = {:?}: use data.goals = \"any\" with the copy tasks",
            cfg.data.target
        )));
    }
    if !(0.0..=1.0).contains(&cfg.data.hide_goal) {
        return Err(Error::Config(format!("data.hide_goal is {} but is a probability: set it in [0, 1] (0 = off)", cfg.data.hide_goal)));
    }
    if !(0.0..=10.0).contains(&cfg.data.goal_noise) {
        return Err(Error::Config(format!("data.goal_noise is {} but is a relative noise norm: set it in [0, 10] (0 = off)", cfg.data.goal_noise)));
    }
    if !(0.0..=5.0).contains(&cfg.data.target_radius) {
        return Err(Error::Config(format!("data.target_radius is {} m: set it in [0, 5] metres (0 = off)", cfg.data.target_radius)));
    }
    if cfg.data.target_radius > 0.0 && cfg.data.target.is_visible() {
        return Err(Error::Config(format!(
            "data.target_radius widens PEANUT-style targets; the copy task data.target = {:?} has its own dilation: set data.target_radius = 0",
            cfg.data.target
        )));
    }
    if !(cfg.optim.room_loss.is_finite() && cfg.optim.room_loss >= 0.0) {
        return Err(Error::Config(format!("optim.room_loss is {}: set the room head's loss weight to a finite value ≥ 0 (e.g. 0.1)", cfg.optim.room_loss)));
    }
    if !(0.0..=1.0).contains(&cfg.data.target_room) {
        return Err(Error::Config(format!("data.target_room is {}: set the room cells' target value in [0, 1] (0 = off)", cfg.data.target_room)));
    }
    if cfg.data.target_room > 0.0 && cfg.data.target.is_visible() {
        return Err(Error::Config(format!(
            "data.target_room extends PEANUT-style targets to the goal's room; the copy task data.target = {:?} has none: set data.target_room = 0",
            cfg.data.target
        )));
    }
    if cfg.data.hide_goal > 0.0 && cfg.data.target.is_visible() {
        return Err(Error::Config(format!("data.hide_goal hides what the copy task data.target = {:?} copies: set data.hide_goal = 0 with the copy tasks", cfg.data.target)));
    }
    let mut excluded = vec![false; ds.manifest.vocab.categories.len()];
    if let Some(split) = &cfg.data.exclude {
        for name in vocab.split(split)? {
            if let Some(i) = ds.manifest.vocab.categories.iter().position(|c| c == name) {
                excluded[i] = true;
            }
        }
    }
    data::SampleSetup::load(cfg, ds, excluded, vocab)
}

fn load_batch(ds: &Dataset, refs: &[(SampleRef, u64)], cfg: &TrainConfig, setup: &data::SampleSetup, table: &EmbeddingTable, names: &[String], kernel: bool) -> Result<Batch> {
    let prepared: Vec<Result<data::Prepared>> = refs
        .par_iter()
        .map(|&(s, seed)| {
            let maps = ds.read_episode(s.episode)?;
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            Ok(prepare(&maps, s, &cfg.model, &cfg.data, &setup.excluded, setup.cell_rooms(ds, s, &maps).as_ref(), &mut rng))
        })
        .collect();
    let mut b = Batch { planes: Vec::new(), sparse: Default::default(), plan: None, target: Vec::new(), goal: Vec::new(), rooms: Vec::new(), n: 0 };
    let mut labelled = false;
    let (c, patch) = (cfg.model.crop, cfg.model.patch);
    for p in prepared {
        let p = p?;
        b.planes.extend_from_slice(&p.planes);
        for &(px, k, v) in &p.entries {
            b.sparse.push(b.n, px as usize, k as usize, v, c, patch);
        }
        b.target.extend_from_slice(&p.target);
        if cfg.model.room_head {
            // a sample of a scene without a layout: no labels for its pixels
            labelled |= !p.rooms.is_empty();
            b.rooms.extend(if p.rooms.is_empty() { vec![0; c * c] } else { p.rooms });
        }
        let goal = table.get(&names[p.goal as usize])?;
        if cfg.data.goal_noise > 0.0 {
            let mut rng = ChaCha8Rng::seed_from_u64(crate::io::hash_seed(&[b"goal_noise", &refs[b.n].1.to_le_bytes()]));
            b.goal.extend(noisy_goal(goal, cfg.data.goal_noise as f32, &mut rng));
        } else {
            b.goal.extend_from_slice(goal);
        }
        b.n += 1;
    }
    if !labelled {
        b.rooms.clear();
    }
    if kernel {
        b.plan = Some(PatchPlan::new(&b.planes, &b.sparse, b.n, c, patch));
        if cfg.model.affinity_channels == 0 {
            b.sparse = Default::default(); // the plan holds it; the affinity tokens need the entries
        }
    }
    Ok(b)
}

/// `goal + n` rescaled to `|goal|`, `n` Gaussian with `E|n| ≈ sigma·|goal|` ([`DataConfig::goal_noise`]).
fn noisy_goal(goal: &[f32], sigma: f32, rng: &mut ChaCha8Rng) -> Vec<f32> {
    use rand::RngExt;
    let norm = goal.iter().map(|v| v * v).sum::<f32>().sqrt();
    let std = sigma * norm / (goal.len() as f32).sqrt();
    // Box–Muller: a standard normal from two uniforms
    let mut normal = || {
        let (u, v): (f32, f32) = (rng.random_range(f32::EPSILON..1.0), rng.random());
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    };
    let noisy: Vec<f32> = goal.iter().map(|&v| v + std * normal()).collect();
    let scale = norm / noisy.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    noisy.into_iter().map(|v| v * scale).collect()
}

/// Whether a backend trains the patch embedding with the host kernel (CPU backends: the
/// kernel is several times faster than burn's generic path there; GPUs keep burn's).
fn uses_patch_kernel(device: &str) -> bool {
    matches!(device, "flex" | "cpu" | "ndarray")
}

fn patch_kernel_of(model: &GoalPredictor, cfg: &ModelConfig) -> PatchKernel {
    PatchKernel::new(model.patch_weight_host(), cfg.embed_dim + 2, cfg.patch * cfg.patch, cfg.patch_dim)
}

/// Tokens `[B, n, D]` of a batch through the kernel, as a tensor on `device`.
fn kernel_tokens(kernel: &mut PatchKernel, plan: &PatchPlan, classes: &[f32], n: usize, cfg: &ModelConfig, device: &Device) -> Tensor<3> {
    let mut tokens = Vec::new();
    kernel.forward(plan, classes, &mut tokens);
    let g = cfg.grid();
    Tensor::<3>::from_data(TensorData::new(tokens, [n, g * g, cfg.patch_dim]), device)
}

fn save_kernel_moments(kernel: &PatchKernel, path: &Path) -> Result<()> {
    let shape = vec![kernel.weight.len()];
    let tensors = [("moment_1", shape.clone(), kernel.moment_1.as_slice()), ("moment_2", shape, kernel.moment_2.as_slice())];
    crate::io::write_atomic(path, &crate::io::f32_safetensors(&tensors, None))
}

fn load_kernel_moments(kernel: &mut PatchKernel, path: &Path, time: i32) -> Result<()> {
    let bytes = crate::io::read(path)?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| Error::format(path, format!("not a safetensors file: {e}; is it truncated?")))?;
    for (name, dst) in [("moment_1", &mut kernel.moment_1), ("moment_2", &mut kernel.moment_2)] {
        let t = st.tensor(name).map_err(|_| Error::format(path, format!("missing tensor {name}")))?;
        if t.dtype() != safetensors::Dtype::F32 || t.shape() != [dst.len()] {
            return Err(Error::format(path, format!("tensor {name} is {:?} {:?}, the model needs F32 [{}]", t.dtype(), t.shape(), dst.len())));
        }
        *dst = crate::io::f32_from_le(t.data());
    }
    kernel.time = time;
    Ok(())
}

/// The samples `fit` trains on: the dataset's `train` split (the first
/// `optim.overfit_batches` batches of it when overfitting); an error when there are none.
pub fn training_samples(cfg: &TrainConfig, ds: &Dataset) -> Result<Vec<SampleRef>> {
    let mut train = ds.samples(Some("train"));
    if train.is_empty() {
        return Err(Error::format(ds.root.join("manifest.json"), "no training samples (no train scene has stored input maps)"));
    }
    if let Some(n) = cfg.optim.overfit_batches {
        train.truncate(n.max(1) * cfg.optim.batch_size);
    }
    Ok(train)
}

/// The batches of epoch `epoch` in the order `fit` trains on them, each sample with the seed of
/// its augmentation and goal draw (shuffled per epoch; fixed when overfitting).
pub fn epoch_batches(cfg: &TrainConfig, train: &[SampleRef], epoch: usize) -> Vec<Vec<(SampleRef, u64)>> {
    let mut order: Vec<usize> = (0..train.len()).collect();
    // overfitting a fixed set: the same batches and per-sample draws every epoch
    let overfit = cfg.optim.overfit_batches.is_some();
    let draw_epoch = if overfit { 0 } else { epoch as u64 };
    if !overfit {
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(cfg.optim.seed ^ (epoch as u64 + 1).wrapping_mul(0x9E37_79B9)));
    }
    order.chunks(cfg.optim.batch_size).map(|ch| ch.iter().map(|&i| (train[i], cfg.optim.seed.wrapping_mul(1_000_003) ^ (draw_epoch << 32) ^ i as u64)).collect()).collect()
}

/// The validation batches (`val` split, centre crops, fixed seeds) and the config they are
/// prepared with (augmentation off).
pub fn validation_batches(cfg: &TrainConfig, val: &[SampleRef]) -> (TrainConfig, Vec<Vec<(SampleRef, u64)>>) {
    let mut vcfg = cfg.clone();
    vcfg.data.augment = AugmentConfig { flip: false, rotate: false, random_crop: false };
    // validation scores the task itself: goals shown and exact, whatever training does
    (vcfg.data.hide_goal, vcfg.data.goal_noise) = (0.0, 0.0);
    let batches = val.chunks(cfg.optim.batch_size).map(|chunk| chunk.iter().enumerate().map(|(i, &s)| (s, 7 + i as u64)).collect()).collect();
    (vcfg, batches)
}

/// `path` made absolute (symlinks resolved where it exists).
fn absolute(path: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(path).or_else(|_| std::path::absolute(path)).map_err(|e| Error::io(path, e))
}

/// Trains; writes `out/{epoch-NNN,last,best}.safetensors`, `out/config.json`, `out/metrics.jsonl`,
/// and the learning curves `out/train_loss.csv` and `out/curves.png` ([`curves`]).
pub fn fit(job: &FitJob, vocab: &Vocabulary) -> Result<FitReport> {
    let cfg = &job.config;
    let ds = Dataset::open(&cfg.data.dir)?;
    ds.require_vocabulary(vocab)?;
    let table = EmbeddingTable::load(&cfg.data.table)?;
    let setup = validate(cfg, &ds, &table, vocab)?;
    let names = ds.manifest.vocab.categories.clone();
    let train = training_samples(cfg, &ds)?;
    let val: Vec<SampleRef> = ds.samples(Some("val"));
    std::fs::create_dir_all(&job.out).map_err(|e| Error::io(&job.out, e))?;
    let _lock = crate::io::DirLock::acquire(&job.out)?;
    crate::io::remove_stale_temporaries(&job.out);
    let recorded = recorded_config(cfg)?;
    prepare_run_folder(&job.out, job.resume, job.overwrite, &serde_json::to_value(&recorded).expect("configs serialise"))?;
    let classes: Vec<f32> = crate::embed::langmap::class_table(&table, &names, &ds.manifest.vocab.other)?;
    let k = names.len() + 1;
    let c = cfg.model.crop;
    let base_device = pick_device(&job.device)?;
    let use_kernel = uses_patch_kernel(&job.device);
    let device = base_device.clone().autodiff();
    let mut model: GoalPredictor = cfg.model.init_seeded(cfg.optim.seed, &device);
    let resume_dir = job.out.join("resume");
    let cfg_json = serde_json::to_value(cfg).expect("configs serialise");
    let state = if job.resume { read_resume_state(&resume_dir, &cfg_json)? } else { None };
    if let Some(st) = &state {
        use burn::module::Module;
        let state_dir = resume_dir.join(&st.dir);
        model = checkpoint::load(&state_dir.join("model.safetensors"), &cfg.model, &device)?.map(&mut IdSetter(st.param_ids.clone().into_iter()));
    }
    let mut optim = adamw(&cfg.optim);
    let mut kernel = use_kernel.then(|| patch_kernel_of(&model, &cfg.model));
    let kernel_opt = AdamW::new(cfg.optim.weight_decay as f32, 1e-8, cfg.optim.grad_clip.map(|c| c as f32));
    if let Some(st) = &state {
        let op = resume_dir.join(&st.dir).join("optimizer.bpk");
        optim = optim.load(&op).map_err(|e| Error::format(&op, format!("cannot read the optimizer state: {e:?}")))?;
        if let Some(k) = kernel.as_mut() {
            let time =
                st.patch_kernel_time.ok_or_else(|| Error::format(resume_dir.join("state.json"), "this resume state was written by a GPU run; resume it with the same --device"))?;
            load_kernel_moments(k, &resume_dir.join(&st.dir).join("patch_adam.safetensors"), time)?;
        }
    }
    let table_t = Tensor::<2>::from_data(TensorData::new(classes.clone(), [k, cfg.model.embed_dim]), &device);
    write_run_config(&job.out, cfg, &recorded, &ds, &table, &trained_scene_ids(&ds, &train))?;
    let steps_per_epoch = train.len().div_ceil(cfg.optim.batch_size);
    // The schedule always spans the configured epochs; --max-steps only stops early.
    let total = steps_per_epoch * cfg.optim.epochs;
    let stop = job.max_steps.unwrap_or(usize::MAX).min(total);
    let mut report = FitReport::default();
    let mut metrics = Vec::new();
    let t0 = Instant::now();
    let mut step = 0usize;
    let mut best = f64::INFINITY;
    let mut start_epoch = 0;
    if let Some(st) = &state {
        step = st.step;
        best = st.best;
        start_epoch = st.epochs_done;
        report.first_loss = st.first_loss;
        report.samples = st.samples;
        metrics = finished_epochs_metrics(&job.out.join("metrics.jsonl"), start_epoch)?;
    }
    let mut step_losses = curves::read_step_losses(&job.out.join(curves::STEP_LOSSES), step)?;
    let ctx = StepContext { cfg, classes: &classes, table: &table_t, device: &device, kernel_opt: &kernel_opt };
    'epochs: for epoch in start_epoch..cfg.optim.epochs {
        let te = Instant::now();
        let batches = epoch_batches(cfg, &train, epoch);
        // Decode + augment on worker threads, a bounded queue ahead of the step.
        let (tx, rx) = sync_channel::<Result<Batch>>(2);
        let mut losses = Vec::new();
        let mut seen = 0usize;
        let mut targets = TargetStats::default();
        let mut slot = Some(model);
        let mut mid: Vec<EpochMetrics> = Vec::new();
        std::thread::scope(|scope| -> Result<()> {
            let (batches, ds, setup, table, names) = (&batches, &ds, &setup, &table, &names);
            // `tx` moves into the producer, so the queue closes when the epoch's batches are sent.
            let producer = scope.spawn(move || {
                for (i, b) in batches.iter().enumerate() {
                    loader_fault_point(epoch, i);
                    if tx.send(load_batch(ds, b, cfg, setup, table, names, use_kernel)).is_err() {
                        break;
                    }
                }
            });
            for batch in rx.iter() {
                if step >= stop {
                    break;
                }
                let mut b = batch?;
                targets.add(&b.target);
                // Reproducible dropout: burn's dropout layers draw from the backend's one
                // process-wide RNG, so the step holds it from seeding to the last draw.
                let _rng = (cfg.model.dropout > 0.0).then(|| crate::model::BACKEND_RNG.lock().unwrap_or_else(|p| p.into_inner()));
                device.seed(cfg.optim.seed ^ (step as u64).wrapping_mul(0x2545_F491_4F6C_DD1D));
                let (x, y, g) = b.tensors(c, cfg.model.embed_dim, &device);
                let current = slot.take().expect("the model is in its slot between steps");
                let lr = learning_rate(&cfg.optim, step, total);
                let (lv, grads) = loss_and_grads(&ctx, &current, &b, (x, y, g), kernel.as_mut(), step, lr)?;
                if !lv.is_finite() {
                    return Err(Error::Config(format!(
                        "loss became {lv} at step {step}; stopping. The last good checkpoint is {} (lower optim.lr or set optim.grad_clip)",
                        job.out.join("last.safetensors").display()
                    )));
                }
                slot = Some(optim.step(lr, current, grads));
                if step == 0 {
                    report.first_loss = lv;
                }
                report.last_loss = lv;
                losses.push(lv);
                seen += b.n;
                step += 1;
                if job.progress && (step % 10 == 0 || step == stop) {
                    eprintln!(
                        "fit: epoch {epoch} step {step}/{total} loss {lv:.5} lr {:.2e} {:.2} samples/s",
                        learning_rate(&cfg.optim, step, total),
                        seen as f64 / te.elapsed().as_secs_f64()
                    );
                }
                let end_of_epoch = step % steps_per_epoch == 0 || step == stop;
                if cfg.optim.eval_every.is_some_and(|e| e > 0 && step % e == 0) && !end_of_epoch && !val.is_empty() && cfg.optim.overfit_batches.is_none() {
                    let v = evaluate(slot.as_ref().expect("the model is in its slot"), kernel.as_mut(), &ds, &val, cfg, &setup, &table, &names, &classes, &base_device)?;
                    mid.push(EpochMetrics::new(
                        epoch,
                        step,
                        &losses,
                        targets,
                        Some(v),
                        learning_rate(&cfg.optim, step, total),
                        seen as f64 / te.elapsed().as_secs_f64(),
                        t0.elapsed().as_secs_f64(),
                    ));
                    if job.progress {
                        eprintln!(
                            "fit: step {step} val loss {:.5} AP {} (chance {}){}",
                            v.loss,
                            v.ap.map_or("–".into(), |a| format!("{a:.4}")),
                            v.chance_ap.map_or("–".into(), |a| format!("{a:.4}")),
                            v.room_accuracy.map_or(String::new(), |a| format!(" room types {a:.3} (majority {:.3})", v.room_majority.unwrap_or(0.0)))
                        );
                    }
                }
            }
            drop(rx);
            // A loader panic closes the queue early: the epoch would look finished. Fail instead,
            // before this epoch's checkpoints and metrics are written.
            producer.join().map_err(|panic| {
                let why = panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned()).unwrap_or_else(|| "unknown panic".into());
                Error::Config(format!("the data loader thread panicked in epoch {epoch} ({why}); no checkpoint was written for this epoch — report it with the dataset and config"))
            })?;
            Ok(())
        })?;
        model = slot.take().expect("the model is back in its slot");
        if let Some(k) = &kernel {
            model = model.with_patch_weight(k.weight.clone());
        }
        report.samples += seen;
        metrics.append(&mut mid);
        report.base_rate_loss = targets.base_rate_loss();
        report.floor_loss = targets.floor_loss();
        let val_scores = if val.is_empty() || cfg.optim.overfit_batches.is_some() {
            None
        } else {
            Some(evaluate(&model, kernel.as_mut(), &ds, &val, cfg, &setup, &table, &names, &classes, &base_device)?)
        };
        let val_loss = val_scores.map(|v| v.loss);
        checkpoint::save(&model, &job.out.join(format!("epoch-{epoch:03}.safetensors")))?;
        checkpoint::save(&model, &job.out.join("last.safetensors"))?;
        let score = val_loss.unwrap_or_else(|| losses.iter().sum::<f64>() / losses.len().max(1) as f64);
        if score < best {
            best = score;
            checkpoint::save(&model, &job.out.join("best.safetensors"))?;
        }
        let record = EpochMetrics::new(
            epoch,
            step,
            &losses,
            targets,
            val_scores,
            learning_rate(&cfg.optim, step, total),
            seen as f64 / te.elapsed().as_secs_f64(),
            t0.elapsed().as_secs_f64(),
        );
        metrics.push(record);
        let lines: String = metrics.iter().map(|m| serde_json::to_string(m).expect("serialise") + "\n").collect();
        crate::io::write_atomic(&job.out.join("metrics.jsonl"), lines.as_bytes())?;
        step_losses.extend(losses.iter().enumerate().map(|(i, &l)| (step - losses.len() + i + 1, l)));
        curves::write_step_losses(&job.out.join(curves::STEP_LOSSES), &step_losses)?;
        curves::plot(&job.out.join(curves::CURVES), &step_losses, &metrics)?;
        report.best_val_loss = val_loss.map(|v| report.best_val_loss.map_or(v, |b: f64| b.min(v)));
        if step % steps_per_epoch == 0 && step > 0 {
            let counters = ResumeState {
                epochs_done: epoch + 1,
                step,
                best,
                first_loss: report.first_loss,
                samples: report.samples,
                param_ids: Vec::new(),
                config: cfg_json.clone(),
                patch_kernel_time: kernel.as_ref().map(|k| k.time),
                dir: format!("epoch-{epoch:03}"),
            };
            save_resume_state(&resume_dir, counters, &model, &optim, kernel.as_ref())?;
        }
        if step >= stop {
            break 'epochs;
        }
    }
    report.steps = step;
    report.seconds = t0.elapsed().as_secs_f64();
    Ok(report)
}

/// The resume state in `resume_dir` (`None`, with a note, when no epoch finished yet); an
/// unreadable state or one of another config is an error.
fn read_resume_state(resume_dir: &Path, cfg_json: &serde_json::Value) -> Result<Option<ResumeState>> {
    let sp = resume_dir.join("state.json");
    if !sp.exists() {
        // killed before its first epoch ended: there is nothing to resume
        eprintln!("fit: no resume state in {} (no epoch finished yet); starting from the beginning", resume_dir.display());
        return Ok(None);
    }
    let st: ResumeState = serde_json::from_str(&crate::io::read_text(&sp)?).map_err(|e| Error::format(&sp, format!("not a resume state: {e}")))?;
    if &st.config != cfg_json {
        return Err(Error::format(&sp, "the run was started with a different config; resume with the same config or start a new --out"));
    }
    Ok(Some(st))
}

/// AdamW with the run's weight decay and optional gradient-norm clipping (paper Sec. 4.2).
fn adamw(o: &OptimConfig) -> burn::optim::ModuleOptimizer {
    let mut a = AdamWConfig::new().with_weight_decay(o.weight_decay as f32).with_epsilon(1e-8);
    if let Some(clip) = o.grad_clip {
        a = a.with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(clip as f32)));
    }
    a.init()
}

/// What every training step reads.
struct StepContext<'a> {
    cfg: &'a TrainConfig,
    /// Class embeddings `[K, C]` (host, for the patch kernel) and as a tensor (for burn).
    classes: &'a [f32],
    table: &'a Tensor<2>,
    device: &'a Device,
    kernel_opt: &'a AdamW,
}

/// One step's BCE loss and the model's gradients for batch `b` (`inputs`: planes, targets,
/// goals). On CPU the patch embedding and attention run as host kernels and the patch kernel
/// takes its own AdamW step here (when the loss is finite); on GPU burn runs throughout.
fn loss_and_grads(
    ctx: &StepContext,
    model: &GoalPredictor,
    b: &Batch,
    inputs: (Tensor<4>, Tensor<4>, Tensor<2>),
    kernel: Option<&mut PatchKernel>,
    step: usize,
    lr: f64,
) -> Result<(f64, GradientsParams)> {
    let (x, y, g) = inputs;
    let (cfg, pos_weight) = (ctx.cfg, ctx.cfg.optim.pos_weight);
    Ok(match (kernel, &b.plan) {
        (Some(k), Some(plan)) => {
            let tokens = kernel_tokens(k, plan, ctx.classes, b.n, &cfg.model, ctx.device);
            let affinity = model.affinity_tokens(x, &b.sparse, g.clone(), ctx.table.clone());
            let rooms = b.room_targets(cfg.model.crop, cfg.model.up_strides[1], ctx.device);
            let out =
                crate::model::host::forward_backward(model, tokens, g, affinity, |l, r| objective(l, r, y, rooms, pos_weight, cfg.optim.room_loss), cfg.optim.seed ^ step as u64);
            if out.loss.is_finite() {
                k.backward(plan, &out.dtokens);
                k.step(lr, ctx.kernel_opt);
            }
            (out.loss, out.grads)
        }
        _ => {
            let (l, r) = model.forward_sparse_heads(x, &b.sparse, g, ctx.table.clone());
            let (loss, reported) = objective(l, r, y, b.room_targets(cfg.model.crop, cfg.model.up_strides[1], ctx.device), pos_weight, cfg.optim.room_loss);
            let lv = reported.into_data().try_to_vec::<f32>().map_err(|e| Error::Config(format!("{e:?}")))?[0] as f64;
            (lv, GradientsParams::from_grads(loss.backward(), model))
        }
    })
}

/// What a run folder holds (`fit --out`): the files [`fit`] writes, the checkpoints
/// `epoch-*.safetensors` and the `resume/` folder.
pub const RUN_FILES: [&str; 7] = ["config.json", "metrics.jsonl", curves::STEP_LOSSES, curves::CURVES, "last.safetensors", "best.safetensors", "resume"];

/// The entries of `out` that belong to a run ([`RUN_FILES`] and `epoch-*.safetensors`), sorted.
pub fn run_entries(out: &Path) -> Result<Vec<String>> {
    let mut found = Vec::new();
    let rd = match std::fs::read_dir(out) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(found),
        Err(e) => return Err(Error::io(out, e)),
    };
    for e in rd {
        let name = e.map_err(|e| Error::io(out, e))?.file_name().to_string_lossy().into_owned();
        if RUN_FILES.contains(&name.as_str()) || (name.starts_with("epoch-") && name.ends_with(".safetensors")) {
            found.push(name);
        }
    }
    found.sort();
    Ok(found)
}

/// Refuses an `out` that already holds a run unless `resume` (continue it) or `overwrite`
/// (its run entries are removed first; other files stay). `recorded` is this run's `train`
/// config as `config.json` records it: a `resume` without a resume state (the run stopped
/// before an epoch finished, or an older ovexp wrote it) restarts from the beginning only
/// when the folder's run had that same config, so that no checkpoint of another config stays.
fn prepare_run_folder(out: &Path, resume: bool, overwrite: bool, recorded: &serde_json::Value) -> Result<()> {
    if resume && overwrite {
        return Err(Error::Config("--resume continues the run in --out and --overwrite removes it: give one of them".into()));
    }
    let found = run_entries(out)?;
    if found.is_empty() {
        return Ok(());
    }
    if resume {
        if out.join("resume").join("state.json").exists() {
            return Ok(()); // the state's own config check follows
        }
        let cfg_path = out.join("config.json");
        let same = crate::io::read_text(&cfg_path).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()).is_some_and(|m| m.get("train") == Some(recorded));
        if !same {
            return Err(Error::format(
                out,
                format!(
                    "--resume: nothing to resume here (no resume/state.json) and the run in it ({}) was not started with this config; pass --overwrite to replace it or choose another --out",
                    found.join(", ")
                ),
            ));
        }
        return Ok(());
    }
    if !overwrite {
        let shown = if found.len() > 6 { format!("{}, … ({} entries)", found[..6].join(", "), found.len()) } else { found.join(", ") };
        return Err(Error::format(out, format!("this folder already holds a run ({shown}); pass --resume to continue it, --overwrite to replace it, or choose another --out")));
    }
    for name in found {
        let p = out.join(&name);
        let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        r.map_err(|e| Error::io(&p, e))?;
    }
    Ok(())
}

/// `cfg` as the run's `config.json` records it: with absolute paths.
fn recorded_config(cfg: &TrainConfig) -> Result<TrainConfig> {
    let mut recorded = cfg.clone();
    recorded.data.dir = absolute(&cfg.data.dir)?;
    recorded.data.table = absolute(&cfg.data.table)?;
    Ok(recorded)
}

/// The ids of the scenes whose maps a run trains on (the samples' scenes), sorted: recorded in
/// the run's `config.json` so that `ovexp-eval` can refuse to score them as held out.
pub fn trained_scene_ids(ds: &Dataset, train: &[SampleRef]) -> Vec<String> {
    let set: std::collections::BTreeSet<&str> = train.iter().map(|s| ds.manifest.episodes[s.episode].scene.as_str()).collect();
    set.into_iter().map(String::from).collect()
}

/// Writes the run's `config.json` (model and train configs, the dataset's vocabulary and
/// generation config, the scenes trained on, the encoder and table hash). It records absolute
/// paths, so `ovexp-eval` finds the dataset and table from any folder.
/// `recorded` is `cfg` with absolute paths ([`recorded_config`]).
fn write_run_config(out: &Path, cfg: &TrainConfig, recorded: &TrainConfig, ds: &Dataset, table: &EmbeddingTable, train_scenes: &[String]) -> Result<()> {
    let meta = serde_json::json!({
        "model": cfg.model, "train": recorded, "vocab": ds.manifest.vocab, "encoder": table.encoder,
        "table_weights_sha256": table.weights_sha256, "generator": concat!("ovexp ", env!("CARGO_PKG_VERSION")),
        "data_generation": ds.manifest.config, "train_scenes": train_scenes,
    });
    crate::io::write_atomic(&out.join("config.json"), &serde_json::to_vec_pretty(&meta).expect("JSON values serialise"))
}

/// Fault injection for the tests, like [`crate::io`]'s: `OVEXP_FAULT_LOADER_PANIC=E:B` makes the
/// loader thread panic before batch B of epoch E, as a bug in decoding would.
fn loader_fault_point(epoch: usize, batch: usize) {
    if let Some(v) = LOADER_FAULT.get_or_init(|| std::env::var("OVEXP_FAULT_LOADER_PANIC").ok()) {
        if v.split_once(':').and_then(|(e, b)| Some((e.parse::<usize>().ok()?, b.parse::<usize>().ok()?))) == Some((epoch, batch)) {
            panic!("injected loader fault (OVEXP_FAULT_LOADER_PANIC={v})");
        }
    }
}

static LOADER_FAULT: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

/// The metrics records of the epochs a resumed run already finished (before `start_epoch`); an
/// unreadable file or line is an error, not a silently shorter history.
fn finished_epochs_metrics(path: &Path, start_epoch: usize) -> Result<Vec<EpochMetrics>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && start_epoch == 0 => String::new(),
        Err(e) => return Err(Error::io(path, e)),
    };
    let mut metrics = Vec::new();
    for (i, l) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let m: EpochMetrics = serde_json::from_str(l).map_err(|e| Error::format(path, format!("line {}: not a metrics record ({e}); fix or remove the line to resume", i + 1)))?;
        if m.epoch < start_epoch {
            metrics.push(m);
        }
    }
    Ok(metrics)
}

/// At an epoch boundary: records what a resumed run needs (model, optimizer, patch-kernel
/// moments, counters) into a fresh folder `resume/<counters.dir>`, committed by `state.json`
/// (written last, atomically); older states are removed.
fn save_resume_state(resume_dir: &Path, mut st: ResumeState, model: &GoalPredictor, optim: &burn::optim::ModuleOptimizer, kernel: Option<&PatchKernel>) -> Result<()> {
    let dir = st.dir.clone();
    let state_dir = resume_dir.join(&dir);
    std::fs::create_dir_all(&state_dir).map_err(|e| Error::io(&state_dir, e))?;
    checkpoint::save(&model, &state_dir.join("model.safetensors"))?;
    let tmp = state_dir.join(".optimizer.bpk.tmp");
    optim.save(&tmp).map_err(|e| Error::format(&tmp, format!("cannot write the optimizer state: {e:?}")))?;
    std::fs::rename(&tmp, state_dir.join("optimizer.bpk")).map_err(|e| Error::io(&state_dir, e))?;
    use burn::module::Module;
    let mut ids = IdCollector(Vec::new());
    model.visit(&mut ids);
    if let Some(k) = kernel {
        save_kernel_moments(k, &state_dir.join("patch_adam.safetensors"))?;
    }
    st.param_ids = ids.0;
    crate::io::write_atomic(&resume_dir.join("state.json"), &serde_json::to_vec_pretty(&st).expect("serialise"))?;
    // older states are superseded (and files of the pre-0.1 layout)
    for e in std::fs::read_dir(&resume_dir).map_err(|e| Error::io(&resume_dir, e))?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name != dir && name != "state.json" {
            let _ = if e.path().is_dir() { std::fs::remove_dir_all(e.path()) } else { std::fs::remove_file(e.path()) };
        }
    }
    Ok(())
}

impl EpochMetrics {
    /// The record after `step`: mean train loss of the epoch so far, its targets' reference
    /// losses, and the validation scores when validation ran.
    #[allow(clippy::too_many_arguments)]
    fn new(epoch: usize, step: usize, losses: &[f64], targets: TargetStats, val: Option<ValScores>, lr: f64, samples_per_s: f64, seconds: f64) -> Self {
        EpochMetrics {
            epoch,
            step,
            train_loss: losses.iter().sum::<f64>() / losses.len().max(1) as f64,
            train_base_rate_loss: Some(targets.base_rate_loss()),
            train_floor_loss: Some(targets.floor_loss()),
            val_loss: val.map(|v| v.loss),
            val_ap: val.and_then(|v| v.ap),
            val_chance_ap: val.and_then(|v| v.chance_ap),
            val_room_accuracy: val.and_then(|v| v.room_accuracy),
            val_room_majority: val.and_then(|v| v.room_majority),
            lr,
            samples_per_s,
            seconds,
        }
    }
}

/// Validation scores of one epoch.
#[derive(Debug, Clone, Copy)]
struct ValScores {
    loss: f64,
    ap: Option<f64>,
    chance_ap: Option<f64>,
    /// The room head's accuracy on labelled pixels unexplored at input time (`model.room_head`).
    room_accuracy: Option<f64>,
    /// The most common room type's share of those pixels: the accuracy of always naming it.
    room_majority: Option<f64>,
}

/// Mean average precision and chance AP over the samples of a batch that hold a target:
/// `logits`, `target` `[n, c²]`, `explored` `[n, c²]` (cells with `explored > 0` are left out
/// unless `all_cells`). Returns sums and the count of samples scored.
fn batch_ap(logits: &[f32], target: &[f32], explored: &[f32], n: usize, all_cells: bool) -> (f64, f64, usize) {
    let cells = logits.len() / n.max(1);
    let (mut ap, mut chance, mut k) = (0.0, 0.0, 0);
    for i in 0..n {
        let r = i * cells..(i + 1) * cells;
        let keep: Vec<usize> = r.clone().filter(|&j| all_cells || explored[j] == 0.0).collect();
        let labels: Vec<bool> = keep.iter().map(|&j| target[j] > 0.5).collect();
        let pos = labels.iter().filter(|&&l| l).count();
        if pos == 0 {
            continue;
        }
        let scores: Vec<f32> = keep.iter().map(|&j| logits[j]).collect();
        ap += crate::metrics::average_precision(&scores, &labels);
        chance += pos as f64 / labels.len() as f64;
        k += 1;
    }
    (ap, chance, k)
}

/// Validation loss and AP (no augmentation, centre crops, eval mode).
#[allow(clippy::too_many_arguments)]
fn evaluate(
    model: &GoalPredictor,
    mut kernel: Option<&mut PatchKernel>,
    ds: &Dataset,
    val: &[SampleRef],
    cfg: &TrainConfig,
    setup: &data::SampleSetup,
    table: &EmbeddingTable,
    names: &[String],
    classes: &[f32],
    device: &Device,
) -> Result<ValScores> {
    use burn::module::Module;
    let m = model.valid();
    let device = device.clone();
    let (vcfg, batches) = validation_batches(cfg, val);
    let (k, c) = (names.len() + 1, cfg.model.crop);
    let table_t = Tensor::<2>::from_data(TensorData::new(classes.to_vec(), [k, cfg.model.embed_dim]), &device);
    let mut total = 0.0;
    let mut n = 0usize;
    let (mut ap, mut chance, mut scored) = (0.0, 0.0, 0usize);
    let (mut right, mut labelled) = (0usize, 0usize);
    let mut by_type = [0usize; crate::model::ROOM_TYPES.len() + 1];
    for refs in &batches {
        let mut b = load_batch(ds, refs, &vcfg, setup, table, names, kernel.is_some())?;
        let explored: Vec<f32> = b.planes.chunks(c * c).skip(1).step_by(2).flatten().copied().collect();
        let target = b.target.clone();
        let (x, y, g) = b.tensors(c, cfg.model.embed_dim, &device);
        let (logits, rooms) = match (kernel.as_deref_mut(), &b.plan) {
            (Some(k), Some(plan)) => {
                let affinity = m.affinity_tokens(x, &b.sparse, g.clone(), table_t.clone());
                crate::model::host::forward_heads(&m, kernel_tokens(k, plan, classes, b.n, &cfg.model, &device), g, affinity)
            }
            _ => m.forward_sparse_heads(x, &b.sparse, g, table_t.clone()),
        };
        if let (Some(r), false) = (rooms, b.rooms.is_empty()) {
            let best: Vec<i64> = r.argmax(1).into_data().convert::<i64>().try_to_vec::<i64>().map_err(|e| Error::Config(format!("{e:?}")))?;
            let k = cfg.model.up_strides[1];
            let (labels, seen) = (block_centres(&b.rooms, b.n, c, k), block_centres(&explored, b.n, c, k));
            for (i, (&l, &p)) in labels.iter().zip(&best).enumerate() {
                if l > 0 && seen[i] == 0.0 {
                    labelled += 1;
                    by_type[l as usize] += 1;
                    right += (p + 1 == l as i64) as usize;
                }
            }
        }
        let lv: Vec<f32> = logits.clone().into_data().try_to_vec::<f32>().map_err(|e| Error::Config(format!("{e:?}")))?;
        let (a, ch, k) = batch_ap(&lv, &target, &explored, b.n, cfg.data.target.is_visible());
        (ap, chance, scored) = (ap + a, chance + ch, scored + k);
        let l = bce_with_logits(logits, y, cfg.optim.pos_weight);
        total += l.into_data().try_to_vec::<f32>().map_err(|e| Error::Config(format!("{e:?}")))?[0] as f64 * b.n as f64;
        n += b.n;
    }
    let mean = |v: f64| (scored > 0).then(|| v / scored as f64);
    let share = |k: usize| (labelled > 0).then(|| k as f64 / labelled as f64);
    let (room_accuracy, room_majority) = (share(right), share(by_type.iter().copied().max().unwrap_or(0)));
    Ok(ValScores { loss: total / n.max(1) as f64, ap: mean(ap), chance_ap: mean(chance), room_accuracy, room_majority })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The room head's loss: ln R for uniform logits, ~0 for confident right ones, large for
    /// confident wrong ones, and unlabelled pixels count for nothing; the labels it reads are
    /// the centres of the head's `k × k` blocks.
    #[test]
    fn the_room_cross_entropy_scores_labelled_pixels_only() {
        let device = Device::flex();
        let r = crate::model::ROOM_TYPES.len();
        let (crop, k) = (8, 4);
        // two samples; sample 0 labels type 3 (label 4) everywhere, sample 1 nothing
        let labels: Vec<u8> = (0..2 * crop * crop).map(|i| if i < crop * crop { 4 } else { 0 }).collect();
        assert_eq!(block_centres(&labels, 2, crop, k), vec![4, 4, 4, 4, 0, 0, 0, 0]);
        let mut centres: Vec<u32> = (0..crop * crop).map(|i| i as u32).collect();
        centres.extend(centres.clone());
        assert_eq!(block_centres(&centres, 2, crop, k)[..4], [18, 22, 50, 54]);
        let b = Batch { planes: vec![], sparse: Default::default(), plan: None, target: vec![], goal: vec![], rooms: labels, n: 2 };
        let (onehot, count) = b.room_targets(crop, k, &device).unwrap();
        assert_eq!((onehot.dims(), count), ([2, r, 2, 2], 4));
        let ce = |logits: Vec<f32>| room_cross_entropy(Tensor::<4>::from_data(TensorData::new(logits, [2, r, 2, 2]), &device), onehot.clone(), count).into_scalar::<f32>();
        assert!((ce(vec![0.0; 2 * r * 4]) - (r as f32).ln()).abs() < 1e-5);
        let confident = |t: usize| (0..2 * r * 4).map(|i| if (i / 4) % r == t { 20.0 } else { 0.0 }).collect::<Vec<f32>>();
        assert!(ce(confident(3)) < 1e-6);
        assert!(ce(confident(5)) > 19.0);
        // without labels there are no targets
        let none = Batch { rooms: vec![], ..b };
        assert!(none.room_targets(crop, k, &device).is_none());
    }

    /// A noisy goal keeps its norm and, for relative noise σ, sits at cosine ≈ 1/√(1+σ²) from
    /// the clean one (the noise is nearly orthogonal in 384 dimensions); σ = 0 would be itself.
    #[test]
    fn noisy_goals_keep_their_norm_at_the_expected_angle() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let goal: Vec<f32> = (0..384).map(|i| ((i * 37 % 11) as f32 - 5.0) / 40.0).collect();
        let norm = goal.iter().map(|v| v * v).sum::<f32>().sqrt();
        for sigma in [0.25f32, 0.5, 1.0] {
            let mut cos = 0.0;
            for _ in 0..200 {
                let n = noisy_goal(&goal, sigma, &mut rng);
                let nn = n.iter().map(|v| v * v).sum::<f32>().sqrt();
                assert!((nn - norm).abs() < 1e-4 * norm);
                cos += n.iter().zip(&goal).map(|(a, b)| a * b).sum::<f32>() / (norm * nn) / 200.0;
            }
            let expected = 1.0 / (1.0 + sigma * sigma).sqrt();
            assert!((cos - expected).abs() < 0.02, "σ {sigma}: mean cosine {cos}, expected {expected}");
        }
    }
}
