//! What proposes long-term goals — a trained checkpoint ([`Predictor`], paper Eq. 6), frontier
//! exploration (FBE: Eq. 6 with a flat prediction = the nearest frontier) or random unexplored
//! cells — and the local planner that walks to them on the agent's own map.
//!
//! Planning runs on a 20 cm grid (4 × 4 map cells): a cell blocks when any of its map cells holds
//! an obstacle; obstacles are dilated by one cell (≥ the agent radius); unknown space is free.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use burn::tensor::{Device, Tensor, TensorData};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::prior::CooccurrencePrior;
use super::select_long_term_goal;
use crate::embed::EmbeddingTable;
use crate::embed::langmap::ClassWeights;
use crate::mapping::CategoricalMap;
use crate::model::patch_kernel::{KernelScratch, PatchKernel, PatchPlan};
use crate::model::{GoalPredictor, ModelConfig, SparseClasses, checkpoint, host};
use crate::sim::{Action, Pose, aim, geodesic_distance};
use crate::train::data::{Warp, warp_sparse};
use crate::{Error, Result};

/// Map cells per planning cell.
pub const COARSE: usize = 4;
/// Map obstacle confidence from which a cell blocks.
const OBSTACLE: u8 = 128;

/// A checkpoint ready for inference on CPU.
pub struct Predictor {
    pub path: PathBuf,
    pub config: ModelConfig,
    /// Epoch from the file name (`epoch-NNN`), if any.
    pub epoch: Option<usize>,
    model: GoalPredictor,
    kernel: PatchKernel,
    /// The class embeddings (`[K, C]`: categories, then `other`) folded into the patch weights,
    /// `[K, P², D]`, once per checkpoint (a query then costs the token sums, not the fold).
    folded: Vec<f32>,
    /// The class embeddings `[K, C]` themselves (the goal-affinity channels score them).
    class_table: Tensor<2>,
    pub table: EmbeddingTable,
    pub categories: Vec<String>,
    /// The dataset the model was trained on (`train.data.dir` of its config), if recorded.
    pub data_dir: Option<PathBuf>,
    device: Device,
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

/// The category names (channel order) checkpoint `path` was trained on, from its `config.json`,
/// without loading the model; with that file's path for messages.
pub fn checkpoint_categories(path: &Path) -> Result<(PathBuf, Vec<String>)> {
    let (cfg_path, meta) = checkpoint_meta(path)?;
    let categories = categories_of(&cfg_path, &meta)?;
    Ok((cfg_path, categories))
}

impl Predictor {
    /// Loads `path` with the `config.json` beside it (written by `ovexp-train fit`).
    pub fn load(path: &Path) -> Result<Self> {
        let (cfg_path, meta) = checkpoint_meta(path)?;
        let config: ModelConfig = serde_json::from_value(meta.get("model").cloned().unwrap_or_default())
            .map_err(|e| Error::format(&cfg_path, format!("`model` is not a model config: {e}")))?;
        let table_path = meta.pointer("/train/data/table").and_then(|v| v.as_str()).map(PathBuf::from)
            .ok_or_else(|| Error::format(&cfg_path, "no train.data.table: which embedding table was the model trained with?"))?;
        let table = EmbeddingTable::load(&table_path)?;
        let categories = categories_of(&cfg_path, &meta)?;
        let data_dir = meta.pointer("/train/data/dir").and_then(|v| v.as_str()).map(PathBuf::from);
        let other = meta.pointer("/vocab/other").and_then(|v| v.as_str()).unwrap_or("other").to_string();
        if table.dim != config.embed_dim {
            return Err(Error::format(&cfg_path, format!("the table {} is {}-d but the model takes {}-d goals", table_path.display(), table.dim, config.embed_dim)));
        }
        let classes = crate::embed::langmap::class_table(&table, &categories, &other)?;
        let device = Device::flex();
        let model = checkpoint::load(path, &config, &device)?;
        let kernel = PatchKernel::inference(model.patch_weight_host(), config.embed_dim + 2, config.patch * config.patch, config.patch_dim);
        let folded = kernel.fold_all(&classes);
        let class_table = Tensor::<2>::from_data(TensorData::new(classes, [categories.len() + 1, config.embed_dim]), &device);
        let epoch = path.file_stem().and_then(|s| s.to_str()).and_then(|s| s.strip_prefix("epoch-")).and_then(|s| s.parse().ok());
        Ok(Predictor { path: path.to_path_buf(), config, epoch, model, kernel, folded, class_table, table, categories, data_dir, device })
    }

    /// The goal embedding of a category name (through the checkpoint's embedding table).
    pub fn goal_embedding(&self, name: &str) -> Result<Vec<f32>> {
        Ok(self.table.get(name)?.to_vec())
    }

    /// The crop window `(row0, col0)` of side `config.crop` around map cell `center`.
    pub fn window(&self, size: usize, center: usize) -> (usize, usize) {
        crop_window(size, self.config.crop, center)
    }

    /// Goal probabilities σ(P) over the whole map: the model sees the crop around `center`
    /// (its training crop), cells outside the crop get 0.
    pub fn probabilities(&self, map: &CategoricalMap, center: usize, goal: &[f32]) -> Vec<f32> {
        let m = map.frame.size;
        let crop = self.config.crop.min(m);
        let (r0, c0) = self.window(m, center);
        let h = crop as f32 / 2.0;
        let warp = Warp { crop, center: (r0 as f32 + h, c0 as f32 + h), angle: 0.0, flip_h: false, flip_v: false };
        let (planes, entries) = warp_sparse(&ClassWeights::from_map(map), &warp);
        let mut sparse = SparseClasses::default();
        for &(px, k, v) in &entries {
            sparse.push(0, px as usize, k as usize, v, crop, self.config.patch);
        }
        let plan = PatchPlan::new(&planes, &sparse, 1, crop, self.config.patch);
        let mut tokens = Vec::new();
        self.kernel.forward_prefolded(&plan, &self.folded, &mut tokens, &mut KernelScratch::default());
        let g = crop / self.config.patch;
        let t = Tensor::<3>::from_data(TensorData::new(tokens, [1, g * g, self.config.patch_dim]), &self.device);
        let goal = Tensor::<2>::from_data(TensorData::new(goal.to_vec(), [1, goal.len()]), &self.device);
        let affinity = self.model.affinity.is_some().then(|| {
            let planes = Tensor::<4>::from_data(TensorData::new(planes, [1, 2, crop, crop]), &self.device);
            self.model.affinity_tokens(planes, &sparse, goal.clone(), self.class_table.clone())
        });
        let p: Vec<f32> = burn::tensor::activation::sigmoid(host::forward(&self.model, t, goal, affinity.flatten())).into_data().try_to_vec::<f32>().expect("the model's logits are f32");
        let mut out = vec![0f32; m * m];
        for r in 0..crop {
            out[(r0 + r) * m + c0..(r0 + r) * m + c0 + crop].copy_from_slice(&p[r * crop..(r + 1) * crop]);
        }
        out
    }
}

/// The window `(row0, col0)` of side `crop` (at most `size`) around map cell `center`, kept
/// inside a `size × size` map.
pub fn crop_window(size: usize, crop: usize, center: usize) -> (usize, usize) {
    let (c, h) = (crop.min(size), crop.min(size) / 2);
    let clamp = |v: usize| v.saturating_sub(h).min(size - c);
    (clamp(center / size), clamp(center % size))
}

/// The agent's map on the planning grid.
pub struct Coarse {
    /// Planning cells per side.
    pub side: usize,
    /// Not blocked after dilation (unknown counts as free).
    pub passable: Vec<bool>,
    /// At least half of the cell's map cells are explored.
    pub explored: Vec<bool>,
    /// Planning cell size (m).
    pub cell: f32,
    /// Holds an obstacle (before dilation).
    blocked: Vec<bool>,
}

impl Coarse {
    /// Builds the grid; `collisions` are planning cells where a forward move was blocked.
    ///
    /// Only the window around the explored part of the map (plus [`MARGIN`] planning cells) is
    /// passable: everything beyond it is unknown, so plans and goals never need it, and
    /// building and searching the grid costs the size of the explored area, not of the map.
    pub fn new(map: &CategoricalMap, collisions: &HashSet<usize>) -> Self {
        let m = map.frame.size;
        let side = m / COARSE;
        let mut blocked = vec![false; side * side];
        let mut explored = vec![0u16; side * side];
        let mut passable = vec![false; side * side];
        let [z0, z1, x0, x1] = known_window(map, side);
        for z in z0..z1 {
            for x in x0..x1 {
                passable[z * side + x] = true;
            }
        }
        for r in z0 * COARSE..(z1 * COARSE).min(m) {
            let row = r * m;
            let lrow = (r / COARSE) * side;
            for c in x0 * COARSE..(x1 * COARSE).min(m) {
                let li = lrow + c / COARSE;
                blocked[li] |= map.obstacle[row + c] >= OBSTACLE;
                explored[li] += (map.explored[row + c] > 0) as u16;
            }
        }
        for z in z0..z1 {
            for x in x0..x1 {
                if blocked[z * side + x] {
                    for (nx, nz) in neighbours(x, z, side, true) {
                        passable[nz * side + nx] = false;
                    }
                }
            }
        }
        // Where forward moves were blocked: obstacles the camera missed (closer than its
        // minimum depth, or below the obstacle band). Not dilated and never freed.
        for &c in collisions {
            if c < passable.len() {
                passable[c] = false;
                blocked[c] = true;
            }
        }
        let half = (COARSE * COARSE / 2) as u16;
        Coarse { side, passable, explored: explored.iter().map(|&e| e >= half).collect(), cell: map.frame.cell * COARSE as f32, blocked }
    }

    /// Planning cell of a map cell.
    pub fn of(&self, map_cell: usize, map_size: usize) -> usize {
        ((map_cell / map_size) / COARSE).min(self.side - 1) * self.side + ((map_cell % map_size) / COARSE).min(self.side - 1)
    }

    /// The map cell at the centre of planning cell `c`.
    pub fn center(&self, c: usize, map_size: usize) -> usize {
        ((c / self.side) * COARSE + COARSE / 2) * map_size + (c % self.side) * COARSE + COARSE / 2
    }

    /// Marks the planning cells within `radius` (m) of planning cell `agent` as explored, so
    /// that goal selection never proposes a goal that counts as reached where the agent stands.
    pub fn exclude_near(&mut self, agent: usize, radius: f32) {
        let side = self.side;
        disc(side, agent, radius / self.cell, |c| self.explored[c] = true);
    }

    /// Marks `visited` planning cells as explored (see [`Visited`]).
    pub fn add_visited(&mut self, visited: &Visited) {
        for (e, &v) in self.explored.iter_mut().zip(&visited.cells) {
            *e |= v;
        }
    }

    /// Passable planning cells within `radius` (m) of any of `cells`, sorted.
    pub fn near(&self, cells: impl IntoIterator<Item = usize>, radius: f32) -> Vec<usize> {
        let mut mark = vec![false; self.passable.len()];
        for c in cells {
            disc(self.side, c, radius / self.cell, |n| mark[n] = true);
        }
        (0..mark.len()).filter(|&c| mark[c] && self.passable[c]).collect()
    }

    /// Whether the straight segment `from → to` (world m) crosses only passable planning cells
    /// (the agent's own cell and `allowed` cells count as passable).
    pub fn line_clear(&self, map: &CategoricalMap, from: (f32, f32), to: (f32, f32), agent: usize, allowed: &[usize]) -> bool {
        let len = ((to.0 - from.0).powi(2) + (to.1 - from.1).powi(2)).sqrt();
        let n = (len / (map.frame.cell * 0.5)).ceil() as usize;
        (1..=n).all(|s| {
            let t = s as f32 / n as f32;
            map.frame.cell_of(from.0 + (to.0 - from.0) * t, from.1 + (to.1 - from.1) * t).is_some_and(|c| {
                let c = self.of(c as usize, map.frame.size);
                self.passable[c] || c == agent || allowed.contains(&c)
            })
        })
    }

    /// Frees the agent's own cell and its unblocked neighbours (it stands there, so the
    /// dilation is too cautious) so it can always plan out of it.
    pub fn free(&mut self, c: usize) {
        self.passable[c] = true;
        for (x, z) in neighbours(c % self.side, c / self.side, self.side, false) {
            let n = z * self.side + x;
            if !self.blocked[n] {
                self.passable[n] = true;
            }
        }
    }
}

/// Planning cells beyond the explored part of the map kept passable (unknown space to plan into).
pub const MARGIN: usize = 3;

/// `[z0, z1, x0, x1)` (planning cells): the bounding box of the map's explored cells grown by
/// [`MARGIN`], or an empty window for an empty map.
fn known_window(map: &CategoricalMap, side: usize) -> [usize; 4] {
    let m = map.frame.size;
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for (r, row) in map.explored.chunks_exact(m).enumerate() {
        if let Some(first) = row.iter().position(|&v| v > 0) {
            let last = row.iter().rposition(|&v| v > 0).unwrap_or(first);
            (r0, r1, c0, c1) = (r0.min(r), r1.max(r), c0.min(first), c1.max(last));
        }
    }
    if r0 == usize::MAX {
        return [0; 4];
    }
    let lo = |v: usize| (v / COARSE).saturating_sub(MARGIN);
    let hi = |v: usize| (v / COARSE + 1 + MARGIN).min(side);
    [lo(r0), hi(r1), lo(c0), hi(c1)]
}

/// Calls `f` on every cell of a `side × side` grid within `radius` cells of cell `center`.
fn disc(side: usize, center: usize, radius: f32, mut f: impl FnMut(usize)) {
    let r = radius.floor() as isize;
    let (cx, cz) = ((center % side) as isize, (center / side) as isize);
    for dz in -r..=r {
        for dx in -r..=r {
            let (x, z) = (cx + dx, cz + dz);
            if x >= 0 && z >= 0 && (x as usize) < side && (z as usize) < side && ((dx * dx + dz * dz) as f32).sqrt() <= radius {
                f(z as usize * side + x as usize);
            }
        }
    }
}

/// Planning cells near the agent's past positions. A level camera never sees the floor within
/// `camera_height / tan(VFOV / 2)` of itself (1.46 m for the ObjectNav camera), so the cells the
/// agent just crossed stay unexplored on its map; counting them as explored for goal selection
/// keeps nearest-frontier goals from pointing back at them, which made the agent oscillate.
pub struct Visited {
    cells: Vec<bool>,
    side: usize,
    radius: f32,
}

impl Visited {
    /// `radius` in planning cells.
    pub fn new(side: usize, radius: f32) -> Self {
        Visited { cells: vec![false; side * side], side, radius }
    }

    pub fn visit(&mut self, cell: usize) {
        let (side, radius) = (self.side, self.radius);
        disc(side, cell, radius, |c| self.cells[c] = true);
    }
}

/// The 8 neighbours (and the cell itself when `with_self`) inside a `side × side` grid.
fn neighbours(x: usize, z: usize, side: usize, with_self: bool) -> impl Iterator<Item = (usize, usize)> {
    (-1isize..=1).flat_map(move |dz| (-1isize..=1).map(move |dx| (dx, dz))).filter_map(move |(dx, dz)| {
        let (nx, nz) = (x as isize + dx, z as isize + dz);
        let inside = nx >= 0 && nz >= 0 && (nx as usize) < side && (nz as usize) < side;
        (inside && (with_self || (dx, dz) != (0, 0))).then_some((nx as usize, nz as usize))
    })
}

/// How long-term goals are chosen.
pub enum GoalPolicy<'a> {
    /// A trained checkpoint: Eq. 6 on its predicted probabilities.
    Model(&'a Predictor),
    /// Frontier-based exploration: Eq. 6 with a flat prediction, i.e. the nearest frontier.
    Frontier,
    /// The non-learned co-occurrence prior ([`super::prior`]): Eq. 6 on its probabilities; its
    /// goal input is [`CooccurrencePrior::goal_weights`].
    Prior(&'a CooccurrencePrior),
    /// A uniformly random reachable unexplored cell.
    Random,
}

impl GoalPolicy<'_> {
    pub fn name(&self) -> String {
        match self {
            GoalPolicy::Model(p) => p.path.file_stem().and_then(|s| s.to_str()).unwrap_or("model").to_string(),
            GoalPolicy::Frontier => "fbe".into(),
            GoalPolicy::Prior(_) => "cooccurrence".into(),
            GoalPolicy::Random => "random".into(),
        }
    }

    /// Goal probabilities over the whole map for the policies that predict them (a checkpoint
    /// sees the crop around map cell `center`; the prior's `goal` is its goal weights).
    pub fn probabilities(&self, map: &CategoricalMap, center: usize, goal: &[f32]) -> Option<Vec<f32>> {
        match self {
            GoalPolicy::Model(p) => Some(p.probabilities(map, center, goal)),
            GoalPolicy::Prior(prior) => Some(prior.probabilities(map, goal, COARSE)),
            GoalPolicy::Frontier | GoalPolicy::Random => None,
        }
    }
}

/// PEANUT's distance scale λ (m).
pub const LAMBDA: f32 = 5.0;

/// Coarse probabilities: each planning cell takes its map cells' maximum.
pub fn coarse_probabilities(prob: &[f32], map_size: usize, side: usize) -> Vec<f32> {
    let mut out = vec![0f32; side * side];
    for r in 0..side * COARSE {
        for c in 0..side * COARSE {
            let li = (r / COARSE) * side + c / COARSE;
            out[li] = out[li].max(prob[r * map_size + c]);
        }
    }
    out
}

/// A long-term goal (planning cell) for `policy` from the agent's planning cell, or `None`
/// when nothing unexplored is reachable. `prob` is the model's map (if any) for heat maps.
pub fn long_term_goal(policy: &GoalPolicy, map: &CategoricalMap, coarse: &Coarse, agent: usize, goal: &[f32], rng: &mut ChaCha8Rng) -> (Option<usize>, Option<Vec<f32>>) {
    let side = coarse.side;
    match policy {
        GoalPolicy::Model(_) | GoalPolicy::Prior(_) => {
            let prob = policy.probabilities(map, coarse.center(agent, map.frame.size), goal).expect("a predicting policy");
            let cp = coarse_probabilities(&prob, map.frame.size, side);
            (select_long_term_goal(&cp, &coarse.passable, &coarse.explored, side, side, agent, coarse.cell, LAMBDA), Some(prob))
        }
        GoalPolicy::Frontier => (select_long_term_goal(&vec![1.0; side * side], &coarse.passable, &coarse.explored, side, side, agent, coarse.cell, LAMBDA), None),
        GoalPolicy::Random => {
            let dist = geodesic_distance(&coarse.passable, side, side, &[agent]);
            let cells: Vec<usize> = (0..side * side).filter(|&c| !coarse.explored[c] && dist[c].is_finite()).collect();
            ((!cells.is_empty()).then(|| cells[rng.random_range(0..cells.len())]), None)
        }
    }
}

/// Walks the distance field towards a set of target planning cells.
#[derive(Default)]
pub struct Navigator {
    pub collisions: HashSet<usize>,
    field: Vec<f32>,
    targets: Vec<usize>,
    since: usize,
}

impl Navigator {
    /// The next action towards `targets`, or `None` if none is reachable from `agent`.
    /// Targets are made passable (an object's own cells are obstacles).
    pub fn act(&mut self, coarse: &Coarse, map: &CategoricalMap, pose: Pose, agent: usize, targets: &[usize]) -> Option<Action> {
        let side = coarse.side;
        if targets != self.targets.as_slice() || self.since >= 5 || self.field.len() != side * side {
            let mut passable = coarse.passable.clone();
            for &t in targets {
                passable[t] = true;
            }
            self.field = geodesic_distance(&passable, side, side, targets);
            self.targets = targets.to_vec();
            self.since = 0;
        }
        self.since += 1;
        if !self.field[agent].is_finite() {
            return None;
        }
        // Follow the field downhill for a few cells and aim at the farthest of them that the
        // agent sees in a straight line over passable cells (no corner cutting).
        let m = map.frame.size;
        let point = |c: usize| map.frame.center(coarse.center(c, m) as u32);
        let (mut cur, mut aim_at) = (agent, agent);
        for _ in 0..3 {
            let best = neighbours(cur % side, cur / side, side, false).map(|(x, z)| z * side + x).min_by(|&a, &b| self.field[a].total_cmp(&self.field[b]));
            match best {
                Some(n) if self.field[n] < self.field[cur] => cur = n,
                _ => break,
            }
            if aim_at != agent && !coarse.line_clear(map, (pose.x, pose.z), point(cur), agent, targets) {
                break;
            }
            aim_at = cur;
        }
        let (x, z) = point(aim_at);
        Some(aim(pose, x, z))
    }

    /// Records a blocked forward move: the planning cells of a 0.2 m wide strip 0.15–0.35 m
    /// ahead (PEANUT's collision map) become obstacles, except the agent's own cell.
    pub fn collided(&mut self, coarse: &Coarse, map: &CategoricalMap, pose: Pose, agent: usize) {
        let (dx, dz) = pose.forward();
        for along in [0.15f32, 0.25, 0.35] {
            for side in [-0.1f32, 0.0, 0.1] {
                let (x, z) = (pose.x + dx * along - dz * side, pose.z + dz * along + dx * side);
                if let Some(c) = map.frame.cell_of(x, z) {
                    let c = coarse.of(c as usize, map.frame.size);
                    if c != agent {
                        self.collisions.insert(c);
                    }
                }
            }
        }
        self.since = usize::MAX; // replan
    }
}
