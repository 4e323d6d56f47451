//! The training config (`ovexp-train fit CONFIG.toml`): its `[data]`, `[model]` and `[optim]`
//! sections with the paper's defaults (Sec. 4.2), and [`validate`], which checks a config
//! against its dataset and embedding table before any training.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::data::{self, AugmentConfig, GoalChoice, TargetKind};
use crate::embed::EmbeddingTable;
use crate::model::ModelConfig;
use crate::store::Dataset;
use crate::vocab::Vocabulary;
use crate::{Error, Result};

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
    /// goal's room, what pays in closed loop (docs/results/2026-12-17-room-oracles.md). The rooms come from the
    /// scenes' floor regions ([`crate::scene::RegionGrid`]), loaded when training starts.
    pub target_room: f64,
    pub augment: AugmentConfig,
    /// Open-vocabulary training maps (`[data.features]`; ours, off by default): the class
    /// features the language maps are made of, redrawn every batch the way the evaluation's
    /// open-vocabulary test maps make them ([`crate::eval::openvocab`]).
    pub features: FeatureMapsConfig,
}

/// `[data.features]`: how a batch's class features are drawn (both off: Eq. 1's category-name
/// embeddings, the paper's). The goal embedding is always the category name's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureMapsConfig {
    /// Every batch, each category's feature is the embedding of one of its HM3DSem raw names,
    /// drawn by their instance counts (`couch` for `sofa`, as the test-time sensor names
    /// instances); from the shipped raw-name table of the training table's encoder.
    pub raw_names: bool,
    /// Every batch, each category's feature is turned to this cosine with itself, in a random
    /// direction (the test maps' modality-gap model, `settings.feature_noise.cosine`); 1 = clean.
    pub cosine: f64,
}

impl Default for FeatureMapsConfig {
    fn default() -> Self {
        FeatureMapsConfig { raw_names: false, cosine: 1.0 }
    }
}

impl FeatureMapsConfig {
    /// Whether a batch's features differ from Eq. 1's.
    pub fn is_on(&self) -> bool {
        self.raw_names || self.cosine < 1.0
    }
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
            features: FeatureMapsConfig::default(),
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
    if !(cfg.data.features.cosine > 0.0 && cfg.data.features.cosine <= 1.0) {
        return Err(Error::Config(format!("data.features.cosine is {}: give the feature–text cosine in (0, 1] (1 = clean features)", cfg.data.features.cosine)));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The defaults are the paper's optimisation (Sec. 4.2) and PEANUT's data: no goal hiding,
    /// noise or widened targets.
    #[test]
    fn the_defaults_are_the_papers() {
        let o = OptimConfig::default();
        assert_eq!((o.epochs, o.batch_size, o.lr, o.weight_decay, o.min_lr), (20, 8, 1e-4, 1e-4, 0.0));
        assert_eq!((o.grad_clip, o.pos_weight, o.overfit_batches, o.eval_every), (None, None, None, None));
        let d = DataConfig::default();
        assert_eq!((d.target, d.goals, d.hide_goal, d.goal_noise, d.target_radius, d.target_room), (TargetKind::Final, GoalChoice::Any, 0.0, 0.0, 0.0, 0.0));
        // an empty file is the defaults
        assert_eq!(toml::from_str::<TrainConfig>("").unwrap(), TrainConfig::default());
    }

    /// A misspelt key is refused, naming the file, rather than silently left at its default.
    #[test]
    fn an_unknown_key_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("train.toml");
        std::fs::write(&path, "[optim]\nlearning_rate = 0.1\n").unwrap();
        let e = TrainConfig::load(&path).unwrap_err().to_string();
        assert!(e.contains("train.toml") && e.contains("learning_rate"), "{e}");
        std::fs::write(&path, "[optim]\nlr = 0.1\nepochs = 2\n").unwrap();
        let cfg = TrainConfig::load(&path).unwrap();
        assert_eq!((cfg.optim.lr, cfg.optim.epochs, cfg.optim.batch_size), (0.1, 2, 8));
    }
}
