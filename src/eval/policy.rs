//! What proposes long-term goals — a trained checkpoint ([`Predictor`], paper Eq. 6), frontier
//! exploration (FBE: Eq. 6 with a flat prediction = the nearest frontier), the co-occurrence
//! prior or random unexplored cells — on the planning grid of [`crate::plan`], which also walks
//! the agent to them.

use std::path::{Path, PathBuf};

use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::prior::CooccurrencePrior;
use super::rooms::RoomKnowledge;
use crate::embed::EmbeddingTable;
use crate::embed::langmap::{ClassWeights, FeatureCounts};
use crate::embed::warp::{Warp, warp_sparse};
use crate::mapping::CategoricalMap;
use crate::model::patch_kernel::{KernelScratch, PatchKernel, PatchPlan};
use crate::model::{GoalPredictor, ModelConfig, SparseClasses, checkpoint, host};
use crate::plan::{CELLS, PlanGrid, frontier_goal, select_long_term_goal};
use crate::sim::geodesic_distance;
use crate::{Error, Result};

/// A checkpoint ready for inference on CPU.
pub struct Predictor {
    pub path: PathBuf,
    pub config: ModelConfig,
    /// Epoch from the file name (`epoch-NNN`), if any.
    pub epoch: Option<usize>,
    model: GoalPredictor,
    kernel: PatchKernel,
    /// The class embeddings (`[K, C]`: categories, then `other`) folded into the patch weights
    /// once per checkpoint (a query then costs the token sums, not the fold).
    classes: FoldedClasses,
    pub table: EmbeddingTable,
    pub categories: Vec<String>,
    /// The background class name (`vocab.other` of the run's config).
    pub other: String,
    /// The dataset the model was trained on (`train.data.dir` of its config), if recorded.
    pub data_dir: Option<PathBuf>,
    /// Test-time augmentation: how many views of the map a query averages (1, 4 or 8; see
    /// [`Predictor::probabilities`]). 1 by default.
    pub views: usize,
    device: Device,
}

/// A class table `[K, C]` folded into a checkpoint's patch weights (`[K, P², D]`), with the
/// table itself (the goal-affinity channels score its rows).
pub struct FoldedClasses {
    folded: Vec<f32>,
    table: Tensor<2>,
    /// `K`.
    pub rows: usize,
}

impl FoldedClasses {
    fn new(kernel: &PatchKernel, table: Vec<f32>, dim: usize, device: &Device) -> Self {
        let rows = table.len() / dim;
        let folded = kernel.fold_all(&table);
        FoldedClasses { folded, table: Tensor::<2>::from_data(TensorData::new(table, [rows, dim]), device), rows }
    }
}

/// The view counts [`Predictor::views`] takes: none, the four flips, the eight symmetries of
/// the square.
pub const TTA_VIEWS: [usize; 3] = [1, 4, 8];

/// View `v` (0..8) of `base`: bit 0 flips left–right, bit 1 up–down, bit 2 turns by 90°. The
/// training augmentation draws all of these (flips and rotations), so the model was trained on
/// every view.
pub fn view_warp(base: Warp, v: usize) -> Warp {
    Warp { flip_h: v & 1 != 0, flip_v: v & 2 != 0, angle: if v & 4 != 0 { std::f32::consts::FRAC_PI_2 } else { 0.0 }, ..base }
}

/// Adds `weight ×` the crop-grid values `p` (`[crop, crop]`, as read through `warp`) to the map
/// cells they were read from (`out`, `size × size`): each output pixel covers a `scale × scale`
/// block of map cells, found through [`Warp::sources`], so any view lands back in the map's frame.
pub fn scatter_view(p: &[f32], warp: &Warp, size: usize, weight: f32, out: &mut [f32]) {
    let s = warp.scale as usize;
    let half = (warp.scale - 1.0) / 2.0;
    let sources = warp.sources();
    for r in 0..warp.crop {
        for c in 0..warp.crop {
            let (y, x) = sources.at(r, c);
            let (br, bc) = ((y - half).round(), (x - half).round());
            if br < 0.0 || bc < 0.0 || br as usize >= size || bc as usize >= size {
                continue;
            }
            let v = p[r * warp.crop + c] * weight;
            for row in br as usize..(br as usize + s).min(size) {
                for cell in &mut out[row * size + bc as usize..(row * size + bc as usize + s).min((row + 1) * size)] {
                    *cell += v;
                }
            }
        }
    }
}

/// The `config.json` beside checkpoint `path` (written by `ovexp-train fit`) and its path.
fn checkpoint_meta(path: &Path) -> Result<(PathBuf, serde_json::Value)> {
    let cfg_path = path.with_file_name("config.json");
    let meta = serde_json::from_str(&crate::io::read_text(&cfg_path)?).map_err(|e| Error::format(&cfg_path, format!("not a checkpoint config: {e}")))?;
    Ok((cfg_path, meta))
}

fn categories_of(cfg_path: &Path, meta: &serde_json::Value) -> Result<Vec<String>> {
    meta.pointer("/vocab/categories").and_then(|v| serde_json::from_value(v.clone()).ok()).ok_or_else(|| Error::format(cfg_path, "no vocab.categories"))
}

fn model_config_of(cfg_path: &Path, meta: &serde_json::Value) -> Result<ModelConfig> {
    serde_json::from_value(meta.get("model").cloned().unwrap_or_default()).map_err(|e| Error::format(cfg_path, format!("`model` is not a model config: {e}")))
}

/// What `ovexp-eval` checks of a checkpoint before loading it, from its `config.json`.
pub struct CheckpointInfo {
    /// The `config.json` (for messages).
    pub config_path: PathBuf,
    /// The category names (channel order) it was trained on.
    pub categories: Vec<String>,
    /// The side of the map window it reads, in map cells ([`ModelConfig::window`]).
    pub window: usize,
    /// The ids of the scenes it trained on (`train_scenes`; `None` in runs written before it
    /// was recorded).
    pub train_scenes: Option<Vec<String>>,
    /// The generation config of the maps it trained on (`data_generation`; `None` in older
    /// runs).
    pub data_generation: Option<crate::store::GenerateConfig>,
}

/// [`CheckpointInfo`] of checkpoint `path`, without loading the model.
pub fn checkpoint_info(path: &Path) -> Result<CheckpointInfo> {
    let (config_path, meta) = checkpoint_meta(path)?;
    let categories = categories_of(&config_path, &meta)?;
    let window = model_config_of(&config_path, &meta)?.window();
    let train_scenes = match meta.get("train_scenes") {
        None => None,
        Some(v) => Some(serde_json::from_value(v.clone()).map_err(|e| Error::format(&config_path, format!("`train_scenes` is not a list of scene ids: {e}")))?),
    };
    let data_generation = match meta.get("data_generation") {
        None => None,
        Some(v) => Some(serde_json::from_value(v.clone()).map_err(|e| Error::format(&config_path, format!("`data_generation` is not a generation config: {e}")))?),
    };
    Ok(CheckpointInfo { config_path, categories, window, train_scenes, data_generation })
}

impl Predictor {
    /// Loads `path` with the `config.json` beside it (written by `ovexp-train fit`).
    pub fn load(path: &Path) -> Result<Self> {
        let (cfg_path, meta) = checkpoint_meta(path)?;
        let config = model_config_of(&cfg_path, &meta)?;
        let table_path = meta
            .pointer("/train/data/table")
            .and_then(|v| v.as_str())
            .map(PathBuf::from)
            .ok_or_else(|| Error::format(&cfg_path, "no train.data.table: which embedding table was the model trained with?"))?;
        let table = EmbeddingTable::load(&table_path)?;
        let categories = categories_of(&cfg_path, &meta)?;
        let data_dir = meta.pointer("/train/data/dir").and_then(|v| v.as_str()).map(PathBuf::from);
        let other = meta.pointer("/vocab/other").and_then(|v| v.as_str()).unwrap_or("other").to_string();
        if table.dim != config.embed_dim {
            return Err(Error::format(&cfg_path, format!("the table {} is {}-d but the model takes {}-d goals", table_path.display(), table.dim, config.embed_dim)));
        }
        let classes = crate::embed::langmap::class_table(&table, &categories, &other)
            .map_err(|e| Error::format(&cfg_path, format!("its categories against the embedding table {}: {e}", table_path.display())))?;
        let device = Device::flex();
        let model = checkpoint::load(path, &config, &device)?;
        let kernel = PatchKernel::inference(model.patch_weight_host(), config.embed_dim + 2, config.patch * config.patch, config.patch_dim);
        let classes = FoldedClasses::new(&kernel, classes, config.embed_dim, &device);
        let epoch = path.file_stem().and_then(|s| s.to_str()).and_then(|s| s.strip_prefix("epoch-")).and_then(|s| s.parse().ok());
        Ok(Predictor { path: path.to_path_buf(), config, epoch, model, kernel, classes, table, categories, other, data_dir, views: 1, device })
    }

    /// The same predictor averaging `views` views per query ([`Self::views`]).
    pub fn with_views(self, views: usize) -> Self {
        Predictor { views, ..self }
    }

    /// The goal embedding of a category name (through the checkpoint's embedding table).
    pub fn goal_embedding(&self, name: &str) -> Result<Vec<f32>> {
        Ok(self.table.get(name)?.to_vec())
    }

    /// Adds to the checkpoint's embedding table the goal names of `names` it lacks (HM3D-OVON
    /// goals outside the vocabulary), embedded with the encoder the table was made with, whose
    /// weights are in `weights` (the same weights: their SHA-256 must be the table's). An error
    /// naming the missing encoder when names are missing and `weights` is `None`.
    pub fn embed_goal_names(&mut self, names: &[String], weights: Option<&Path>) -> Result<()> {
        let missing: Vec<String> = names.iter().filter(|n| self.table.get(n).is_err()).cloned().collect();
        if missing.is_empty() {
            return Ok(());
        }
        let table = &self.table;
        let shown = missing.iter().take(5).map(|n| format!("{n:?}")).collect::<Vec<_>>().join(", ");
        let Some(weights) = weights else {
            return Err(Error::Config(format!(
                "{} goal names ({shown}{}) are not in the embedding table of {} (encoder {}): pass --encoder-weights DIR with that encoder's weights (SHA-256 {}) to embed them",
                missing.len(),
                if missing.len() > 5 { ", …" } else { "" },
                self.path.display(),
                table.encoder,
                table.weights_sha256
            )));
        };
        let fresh = crate::embed::embed_like(table, &missing, weights, "ovexp-eval (goal names of an episode file)").map_err(|e| Error::Config(format!("{e} (the table of {})", self.path.display())))?;
        let mut names = table.names.clone();
        names.extend(fresh.names);
        let mut vectors = table.vectors.clone();
        vectors.extend(fresh.vectors);
        self.table = EmbeddingTable::new(names, vectors, table.dim, &table.encoder, &table.weights_sha256, &table.prompt, table.normalized, &table.command).map_err(Error::Config)?;
        Ok(())
    }

    /// The window `(row0, col0)` of side `config.window()` (map cells) around map cell `center`.
    pub fn window(&self, size: usize, center: usize) -> (usize, usize) {
        crop_window(size, self.config.window(), center)
    }

    /// Goal probabilities σ(P) over the whole map: the model sees the window around `center`
    /// (its training crop, every `input_stride`-th cell), cells outside the window get 0. With
    /// [`Self::views`] > 1 the probabilities are the mean over that many flipped and turned
    /// views of the window ([`view_warp`]), each mapped back to the map's frame.
    pub fn probabilities(&self, map: &CategoricalMap, center: usize, goal: &[f32]) -> Vec<f32> {
        self.probabilities_of(&ClassWeights::from_map(map), &self.classes, center, goal)
    }

    /// [`Self::probabilities`] for class weights over another class table, folded by
    /// [`Self::fold_classes`]: an Eq. 2 map over a feature vocabulary
    /// ([`crate::embed::langmap::FeatureCounts::class_weights`]) reads through the same fast
    /// path as a language map.
    pub fn probabilities_of(&self, weights: &ClassWeights, classes: &FoldedClasses, center: usize, goal: &[f32]) -> Vec<f32> {
        assert_eq!(weights.classes, classes.rows, "class weights over {} classes for a table of {}", weights.classes, classes.rows);
        let m = weights.size;
        let crop = self.config.crop.min(m / self.config.input_stride);
        let goal = Tensor::<2>::from_data(TensorData::new(goal.to_vec(), [1, goal.len()]), &self.device);
        self.over_views(m, crop, center, |warp| self.view_probabilities(weights, classes, warp, goal.clone()))
    }

    /// Folds a class table `[K, C]` (rows of this model's embedding size) into the patch
    /// weights, for [`Self::probabilities_of`].
    ///
    /// # Errors
    /// [`Error::Config`] when the table is not whole `C`-d rows or has more rows than class
    /// weights can index (65,536).
    pub fn fold_classes(&self, table: Vec<f32>) -> Result<FoldedClasses> {
        let c = self.config.embed_dim;
        if table.is_empty() || table.len() % c != 0 || table.len() / c > u16::MAX as usize + 1 {
            return Err(Error::Config(format!("a class table for {} must be 1 to 65,536 rows of {c} values; got {} values", self.path.display(), table.len())));
        }
        Ok(FoldedClasses::new(&self.kernel, table, c, &self.device))
    }

    /// The mean over [`Self::views`] views of the window of `crop` input pixels (at the input
    /// stride) around map cell `center` of σ(P) from `view` (the crop grid's probabilities read
    /// through a view's warp), each scattered back into the `size × size` map's frame.
    fn over_views(&self, size: usize, crop: usize, center: usize, mut view: impl FnMut(&Warp) -> Vec<f32>) -> Vec<f32> {
        let s = self.config.input_stride;
        let win = crop * s;
        let (r0, c0) = crop_window(size, win, center);
        let h = win as f32 / 2.0;
        let base = Warp { crop, center: (r0 as f32 + h, c0 as f32 + h), angle: 0.0, flip_h: false, flip_v: false, scale: s as f32 };
        let views = self.views.max(1);
        let mut out = vec![0f32; size * size];
        for v in 0..views {
            let warp = view_warp(base, v);
            let p = view(&warp);
            scatter_view(&p, &warp, size, 1.0 / views as f32, &mut out);
        }
        out
    }

    /// [`Self::probabilities`] for a dense `(C + 2) × M × M` map — a language map (Eq. 1) or a
    /// vision map (Eq. 2) — read through the explicit patch embedding: the same window, stride,
    /// views and output placement. `map` is row-major `[C + 2, M, M]` with `C` the model's
    /// embedding size.
    ///
    /// # Errors
    /// [`Error::Config`] when the map's shape does not fit the model or the goal's size differs.
    pub fn probabilities_dense(&self, map: &[f32], size: usize, center: usize, goal: &[f32]) -> Result<Vec<f32>> {
        let ch = self.config.embed_dim + 2;
        if map.len() != ch * size * size {
            return Err(Error::Config(format!("the map must be ({ch}, M, M) = {} channels (obstacle, explored, {} features) for {}; got {} values for M = {size}", ch, self.config.embed_dim, self.path.display(), map.len())));
        }
        self.check_goal(goal)?;
        let s = self.config.input_stride;
        let crop = self.config.crop;
        if crop * s > size {
            return Err(Error::Config(format!("a {size}×{size} map is smaller than the window of {} ({}×{} cells at stride {s}): pad the map", self.path.display(), crop * s, crop * s)));
        }
        Ok(self.over_views(size, crop, center, |warp| {
            let logits = self.logits_dense(crate::embed::warp::warp_dense(map, ch, size, warp), crop, goal);
            logits.iter().map(|&l| 1.0 / (1.0 + (-l).exp())).collect()
        }))
    }

    /// The model's raw logits `[S, S]` for one model input `x` `[C + 2, S, S]` (S = the crop; the
    /// positional embedding fixes it): no window, stride or views.
    ///
    /// # Errors
    /// [`Error::Config`] when the shapes do not fit the model.
    pub fn logits(&self, x: &[f32], side: usize, goal: &[f32]) -> Result<Vec<f32>> {
        let ch = self.config.embed_dim + 2;
        if x.len() != ch * side * side || side != self.config.crop {
            return Err(Error::Config(format!("the model input must be ({ch}, S, S) with S = {} (the crop of {}); got {} values for S = {side}", self.config.crop, self.path.display(), x.len())));
        }
        self.check_goal(goal)?;
        Ok(self.logits_dense(x.to_vec(), side, goal))
    }

    /// Checks a goal embedding's size and values against the model.
    ///
    /// # Errors
    /// [`Error::Config`] naming the checkpoint when it has the wrong size or a non-finite value.
    pub fn check_goal(&self, goal: &[f32]) -> Result<()> {
        if goal.len() != self.config.embed_dim || goal.iter().any(|v| !v.is_finite()) {
            return Err(Error::Config(format!("the goal embedding must be {} finite values for {}; got {}", self.config.embed_dim, self.path.display(), goal.len())));
        }
        Ok(())
    }

    fn logits_dense(&self, x: Vec<f32>, side: usize, goal: &[f32]) -> Vec<f32> {
        let (ch, p) = (self.config.embed_dim + 2, self.config.patch);
        let g = Tensor::<2>::from_data(TensorData::new(goal.to_vec(), [1, goal.len()]), &self.device);
        let tokens = self.kernel.forward_dense(&x, side, p);
        let n = (side / p) * (side / p);
        let t = Tensor::<3>::from_data(TensorData::new(tokens, [1, n, self.config.patch_dim]), &self.device);
        let affinity = self.model.affinity.as_ref().map(|a| a.from_map(Tensor::<4>::from_data(TensorData::new(x, [1, ch, side, side]), &self.device), g.clone(), p));
        host::forward(&self.model, t, g, affinity).into_data().try_to_vec::<f32>().expect("the model's logits are f32")
    }

    /// σ(P) on the crop grid (`[crop, crop]`) of the map's class weights read through `warp`.
    fn view_probabilities(&self, weights: &ClassWeights, classes: &FoldedClasses, warp: &Warp, goal: Tensor<2>) -> Vec<f32> {
        let crop = warp.crop;
        let (planes, entries) = warp_sparse(weights, warp);
        let mut sparse = SparseClasses::default();
        for &(px, k, v) in &entries {
            sparse.push(0, px as usize, k as usize, v, crop, self.config.patch);
        }
        let plan = PatchPlan::new(&planes, &sparse, 1, crop, self.config.patch);
        let mut tokens = Vec::new();
        self.kernel.forward_prefolded(&plan, &classes.folded, &mut tokens, &mut KernelScratch::default());
        let g = crop / self.config.patch;
        let t = Tensor::<3>::from_data(TensorData::new(tokens, [1, g * g, self.config.patch_dim]), &self.device);
        let affinity = self.model.affinity.is_some().then(|| {
            let planes = Tensor::<4>::from_data(TensorData::new(planes, [1, 2, crop, crop]), &self.device);
            self.model.affinity_tokens(planes, &sparse, goal.clone(), classes.table.clone())
        });
        burn::tensor::activation::sigmoid(host::forward(&self.model, t, goal, affinity.flatten())).into_data().try_to_vec::<f32>().expect("the model's logits are f32")
    }
}

/// The window `(row0, col0)` of side `crop` (at most `size`) around map cell `center`, kept
/// inside a `size × size` map.
pub fn crop_window(size: usize, crop: usize, center: usize) -> (usize, usize) {
    let (c, h) = (crop.min(size), crop.min(size) / 2);
    let clamp = |v: usize| v.saturating_sub(h).min(size - c);
    (clamp(center / size), clamp(center % size))
}

/// How long-term goals are chosen.
pub enum GoalPolicy<'a> {
    /// A trained checkpoint: Eq. 6 on its predicted probabilities.
    Model(&'a Predictor),
    /// A trained checkpoint reading open-vocabulary test maps ([`super::openvocab`]): Eq. 6 on
    /// its probabilities of the agent's Eq. 2 feature map. Its goal input is the checkpoint's.
    OpenVocab(&'a Predictor, &'a super::openvocab::OpenVocabModel),
    /// Frontier-based exploration: Eq. 6 with a flat prediction, i.e. the nearest frontier.
    Frontier,
    /// The non-learned co-occurrence prior ([`super::prior`]): Eq. 6 on its probabilities; its
    /// goal input is [`CooccurrencePrior::goal_weights`].
    Prior(&'a CooccurrencePrior),
    /// A uniformly random reachable unexplored cell.
    Random,
    /// The upper bound of Eq. 6: the goal's true cells as the prediction. Its goal input is the
    /// world positions `[x0, z0, x1, z1, …]` of the goal's ground-truth cells (hidden from the
    /// agent's map until seen); every other cell gets [`ORACLE_FLOOR`], so once the goal's cells
    /// are all explored it falls back to the nearest unexplored cell.
    Oracle,
    /// A room oracle ([`super::rooms`], a diagnostic ceiling): Eq. 6 on `p(goal | room type)`
    /// of the rooms it knows. Its goal input is [`super::rooms::goal_input`].
    Rooms(RoomKnowledge),
}

/// What a policy is told about an episode's goal. Which variant a policy reads is fixed by the
/// policy ([`GoalPolicy::probabilities`] refuses a mismatch), so a goal embedding can never be
/// read as category weights or as cell positions.
#[derive(Debug, Clone, PartialEq)]
pub enum GoalInput {
    /// Nothing: frontier exploration and random goals do not look at the goal.
    None,
    /// A checkpoint's goal embedding ([`Predictor::goal_embedding`]; text, a file or free text).
    Embedding(Vec<f32>),
    /// The co-occurrence prior's weight of every category ([`CooccurrencePrior::goal_weights`]).
    CategoryWeights(Vec<f32>),
    /// The ground-truth oracle's world positions of the goal's true cells, `[x0, z0, x1, z1, …]`.
    TrueCells(Vec<f32>),
    /// A room oracle's input ([`super::rooms::goal_input`]).
    Rooms(Vec<f32>),
}

impl GoalInput {
    fn kind(&self) -> &'static str {
        match self {
            GoalInput::None => "no goal input",
            GoalInput::Embedding(_) => "a goal embedding",
            GoalInput::CategoryWeights(_) => "category weights",
            GoalInput::TrueCells(_) => "the goal's true cells",
            GoalInput::Rooms(_) => "a room oracle's input",
        }
    }
}

/// The probability the [`GoalPolicy::Oracle`] gives cells without the goal.
pub const ORACLE_FLOOR: f32 = 1e-4;

impl GoalPolicy<'_> {
    pub fn name(&self) -> String {
        match self {
            GoalPolicy::Model(p) => p.path.file_stem().and_then(|s| s.to_str()).unwrap_or("model").to_string(),
            GoalPolicy::OpenVocab(p, m) => format!("{} {}", GoalPolicy::Model(p).name(), m.maps.name()),
            GoalPolicy::Frontier => "fbe".into(),
            GoalPolicy::Prior(_) => "cooccurrence".into(),
            GoalPolicy::Random => "random".into(),
            GoalPolicy::Oracle => "ground_truth".into(),
            GoalPolicy::Rooms(k) => k.method_name().into(),
        }
    }

    /// The goal input this policy needs for goal `name`, where it needs no more than the name
    /// (a checkpoint: its embedding; the prior: its weights; FBE and random: none). The oracles'
    /// inputs come from the scene: [`GoalInput::TrueCells`], [`GoalInput::Rooms`].
    pub fn goal_input(&self, name: &str) -> Result<GoalInput> {
        Ok(match self {
            GoalPolicy::Model(p) | GoalPolicy::OpenVocab(p, _) => GoalInput::Embedding(p.goal_embedding(name)?),
            GoalPolicy::Prior(p) => GoalInput::CategoryWeights(p.goal_weights(name)?),
            GoalPolicy::Frontier | GoalPolicy::Random => GoalInput::None,
            GoalPolicy::Oracle | GoalPolicy::Rooms(_) => {
                return Err(Error::Runtime(format!("policy {} takes its goal input from the scene, not from the goal name {name:?}", self.name())));
            }
        })
    }

    /// Goal probabilities over the whole map for the policies that predict them (a checkpoint
    /// sees the crop around map cell `center`), `None` for FBE and random goals.
    ///
    /// # Errors
    /// [`Error::Runtime`] when `goal` is not the input this policy reads.
    pub fn probabilities(&self, map: &CategoricalMap, center: usize, goal: &GoalInput) -> Result<Option<Vec<f32>>> {
        self.probabilities_with(map, None, center, goal)
    }

    /// [`Self::probabilities`] with the agent's open-vocabulary feature map, which
    /// [`GoalPolicy::OpenVocab`] reads (with the planes of `map`).
    ///
    /// # Errors
    /// [`Error::Runtime`] when `goal` is not the input this policy reads, or an open-vocabulary
    /// policy has no feature map.
    pub fn probabilities_with(&self, map: &CategoricalMap, features: Option<&FeatureCounts>, center: usize, goal: &GoalInput) -> Result<Option<Vec<f32>>> {
        Ok(match (self, goal) {
            (GoalPolicy::Model(p), GoalInput::Embedding(e)) => Some(p.probabilities(map, center, e)),
            (GoalPolicy::OpenVocab(p, m), GoalInput::Embedding(e)) => {
                let features = features.ok_or_else(|| Error::Runtime(format!("policy {} reads open-vocabulary maps, and the agent made none", self.name())))?;
                Some(p.probabilities_of(&features.class_weights(map, m.vocabulary.background()), &m.folded, center, e))
            }
            (GoalPolicy::Prior(prior), GoalInput::CategoryWeights(w)) => Some(prior.probabilities(map, w, CELLS)),
            (GoalPolicy::Oracle, GoalInput::TrueCells(points)) => Some(oracle_probabilities(map, points)),
            (GoalPolicy::Rooms(k), GoalInput::Rooms(input)) => Some(super::rooms::probabilities(map, input, *k)),
            (GoalPolicy::Frontier | GoalPolicy::Random, GoalInput::None) => None,
            (policy, input) => return Err(Error::Runtime(format!("policy {} was given {}, which it does not read", policy.name(), input.kind()))),
        })
    }
}

/// [`GoalPolicy::Oracle`]'s map: 1 at the cells of `map` holding one of the world positions
/// `points` (`[x0, z0, x1, z1, …]`), [`ORACLE_FLOOR`] elsewhere.
pub fn oracle_probabilities(map: &CategoricalMap, points: &[f32]) -> Vec<f32> {
    let mut out = vec![ORACLE_FLOOR; map.frame.size * map.frame.size];
    for p in points.chunks_exact(2) {
        if let Some(c) = map.frame.cell_of(p[0], p[1]) {
            out[c as usize] = 1.0;
        }
    }
    out
}

/// Coarse probabilities: each planning cell takes its map cells' maximum.
pub fn coarse_probabilities(prob: &[f32], map_size: usize, side: usize) -> Vec<f32> {
    let mut out = vec![0f32; side * side];
    for r in 0..side * CELLS {
        for c in 0..side * CELLS {
            let li = (r / CELLS) * side + c / CELLS;
            out[li] = out[li].max(prob[r * map_size + c]);
        }
    }
    out
}

/// A long-term goal (planning cell) for `policy` from the agent's planning cell, or `None`
/// when nothing unexplored is reachable, by Eq. 6 with distance scale `lambda` (m) for the
/// predicting policies. `prob` is the model's map (if any) for heat maps.
///
/// # Errors
/// [`Error::Runtime`] naming the policy when its probabilities hold a NaN (a diverged
/// checkpoint, say): Eq. 6 cannot rank them, and a NaN must not pick goals silently.
pub fn long_term_goal(
    policy: &GoalPolicy,
    map: &CategoricalMap,
    grid: &PlanGrid,
    agent: usize,
    goal: &GoalInput,
    lambda: f32,
    rng: &mut ChaCha8Rng,
) -> Result<(Option<usize>, Option<Vec<f32>>)> {
    long_term_goal_with(policy, map, None, grid, agent, goal, lambda, rng)
}

/// [`long_term_goal`] with the agent's open-vocabulary feature map
/// ([`GoalPolicy::probabilities_with`]).
#[allow(clippy::too_many_arguments)]
pub fn long_term_goal_with(
    policy: &GoalPolicy,
    map: &CategoricalMap,
    features: Option<&FeatureCounts>,
    grid: &PlanGrid,
    agent: usize,
    goal: &GoalInput,
    lambda: f32,
    rng: &mut ChaCha8Rng,
) -> Result<(Option<usize>, Option<Vec<f32>>)> {
    let side = grid.side;
    let prob = policy.probabilities_with(map, features, grid.center(agent, map.frame.size), goal)?;
    Ok(match policy {
        GoalPolicy::Model(_) | GoalPolicy::OpenVocab(..) | GoalPolicy::Prior(_) | GoalPolicy::Oracle | GoalPolicy::Rooms(_) => {
            let prob = prob.expect("a predicting policy has probabilities");
            if let Some(i) = prob.iter().position(|p| p.is_nan()) {
                let what = match policy {
                    GoalPolicy::Model(p) | GoalPolicy::OpenVocab(p, _) => format!("checkpoint {}", p.path.display()),
                    _ => format!("policy {}", policy.name()),
                };
                return Err(Error::Runtime(format!(
                    "{what} predicted NaN (map cell {i} and {} more) for a long-term goal; Eq. 6 cannot rank NaN — the model has diverged: evaluate an earlier epoch or retrain with a lower learning rate",
                    prob.iter().filter(|p| p.is_nan()).count() - 1
                )));
            }
            let cp = coarse_probabilities(&prob, map.frame.size, side);
            (select_long_term_goal(&cp, &grid.passable, &grid.explored, side, side, agent, grid.cell, lambda), Some(prob))
        }
        GoalPolicy::Frontier => (frontier_goal(grid, agent), None),
        GoalPolicy::Random => {
            let dist = geodesic_distance(&grid.passable, side, side, &[agent]);
            let cells: Vec<usize> = (0..side * side).filter(|&c| !grid.explored[c] && dist[c].is_finite()).collect();
            ((!cells.is_empty()).then(|| cells[rng.random_range(0..cells.len())]), None)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::MapFrame;
    use rand::SeedableRng;

    #[test]
    fn a_policy_refuses_a_goal_input_it_does_not_read() {
        let map = CategoricalMap::new(MapFrame { center_x: 0.0, center_z: 0.0, size: 48, cell: 0.05 }, 4);
        let err = GoalPolicy::Oracle.probabilities(&map, 0, &GoalInput::Embedding(vec![0.0; 8])).unwrap_err().to_string();
        assert!(err.contains("ground_truth") && err.contains("goal embedding"), "{err}");
        assert!(GoalPolicy::Frontier.probabilities(&map, 0, &GoalInput::TrueCells(vec![0.0, 0.0])).is_err());
        assert_eq!(GoalPolicy::Frontier.probabilities(&map, 0, &GoalInput::None).unwrap(), None);
        let oracle = GoalPolicy::Oracle.probabilities(&map, 0, &GoalInput::TrueCells(vec![0.01, 0.01])).unwrap().expect("the oracle predicts");
        assert_eq!(oracle.iter().filter(|&&p| p == 1.0).count(), 1);
        assert_eq!(GoalPolicy::Random.goal_input("chair").unwrap(), GoalInput::None);
        assert!(GoalPolicy::Oracle.goal_input("chair").is_err(), "the oracle's input comes from the scene");
    }

    /// Every test-time view of a window, read through its warp and scattered back, lands on the
    /// cells it was read from: each window cell gets exactly one value per view (none outside),
    /// and a random obstacle pattern comes back the same as through the plain view — at 5 cm
    /// (every cell read) and at 10 cm (2 × 2 blocks, averaged by the bilinear read).
    #[test]
    fn every_view_scatters_back_onto_the_cells_it_read() {
        let size = 64;
        let mut map = CategoricalMap::new(MapFrame { center_x: 0.0, center_z: 0.0, size, cell: 0.05 }, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for v in map.obstacle.iter_mut() {
            *v = rng.random_range(0..2u8) * 255;
        }
        map.explored.fill(255);
        let weights = ClassWeights::from_map(&map);
        for scale in [1usize, 2] {
            let crop = 24;
            let (r0, c0) = (5, 9);
            let h = (crop * scale) as f32 / 2.0;
            let base = Warp { crop, center: (r0 as f32 + h, c0 as f32 + h), angle: 0.0, flip_h: false, flip_v: false, scale: scale as f32 };
            let back = |v: usize, plane: usize| {
                let warp = view_warp(base, v);
                let (planes, _) = warp_sparse(&weights, &warp);
                let mut out = vec![0f32; size * size];
                scatter_view(&planes[plane * crop * crop..(plane + 1) * crop * crop], &warp, size, 1.0, &mut out);
                out
            };
            let plain = back(0, 0);
            for v in 0..8 {
                let cover = back(v, 1);
                for (i, &x) in cover.iter().enumerate() {
                    let inside = (r0..r0 + crop * scale).contains(&(i / size)) && (c0..c0 + crop * scale).contains(&(i % size));
                    assert!((x - if inside { 1.0 } else { 0.0 }).abs() < 1e-4, "scale {scale}, view {v}, cell {i}: covered {x}");
                }
                let obstacle = back(v, 0);
                let worst = obstacle.iter().zip(&plain).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
                assert!(worst < 1e-4, "scale {scale}, view {v}: {worst} off the plain view");
            }
            // the plain view at 5 cm is the map itself inside the window
            if scale == 1 {
                for r in r0..r0 + crop {
                    for c in c0..c0 + crop {
                        assert_eq!(plain[r * size + c], weights.obstacle[r * size + c]);
                    }
                }
            }
        }
    }
}
