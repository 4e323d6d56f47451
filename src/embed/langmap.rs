//! Language maps (paper Eq. 1) and vision maps (Eq. 2).
//!
//! **Eq. 1.** From a categorical map `M` (N categories), each cell's language feature is
//! `M_L = Σ_i M_i f_i / Σ_i M_i`, `f_i` the text embedding of category `i`; explored cells
//! holding no category are weighted fully to `other`; unexplored cells are zero. The output has
//! `C + 2` channels: obstacle, explored, then the `C` feature dimensions. Language maps are built
//! on the fly from the stored categorical maps, never stored.
//!
//! **Fast path.** The patch embedding is linear, so `PE(M_L) = PE'(S)` where `S` holds the
//! per-cell class weights (`N` categories + `other`, summing to 1 on explored cells) and
//! `W' = W·E` folds the table into the patch weights ([`fold_patch_weights`]). [`ClassWeights`]
//! is `S` in sparse form (most cells hold one class), built in a few milliseconds for 960².
//!
//! **Eq. 2.** [`VisionMapAccumulator`] keeps a per-cell running mean of C-dim point features
//! (`M_t = (M_{t-1}·N_{t-1} + m_t) / (N_{t-1} + 1)`) with a count map, for maps built from
//! external dense features (LSeg). Every map records its encoder id; pairing it with goal
//! embeddings from another encoder is an error ([`check_same_encoder`]).

use std::path::Path;

use crate::mapping::CategoricalMap;
use crate::{Error, Result};

/// Per-cell class weights `S` of Eq. 1 in sparse form. Classes `0..N` are the categories, `N` is
/// `other`. On an explored cell the weights sum to 1; elsewhere there are none.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassWeights {
    pub size: usize,
    pub classes: usize,
    /// Obstacle and explored confidences in `[0, 1]`, row-major `M × M`.
    pub obstacle: Vec<f32>,
    pub explored: Vec<f32>,
    /// `(cell, class, weight)` sorted by cell then class.
    pub entries: Vec<(u32, u16, f32)>,
}

impl ClassWeights {
    /// Builds `S` from a categorical map (`N = map.categories`, class `N` = `other`).
    pub fn from_map(map: &CategoricalMap) -> Self {
        Self::normalised(map, map.categories, &map.semantic_sorted())
    }

    /// `S` from per-cell class amounts `sorted` (`(cell, class, amount)` sorted by cell, classes
    /// `0..background`) on the planes of `planes`: each cell's classes weighted by their share of
    /// its amount, an explored cell without any weighted fully to class `background` (Eq. 1's
    /// `other`). The categorical map's confidences ([`Self::from_map`]) and Eq. 2's point counts
    /// ([`FeatureCounts::class_weights`]) both go through it.
    fn normalised<V: Copy + Into<u32>>(planes: &CategoricalMap, background: usize, sorted: &[(u32, u16, V)]) -> Self {
        let n = planes.frame.size * planes.frame.size;
        let mut entries = Vec::with_capacity(sorted.len() + n / 8);
        let mut j = 0;
        for cell in 0..n as u32 {
            let start = j;
            let mut total = 0u32;
            while j < sorted.len() && sorted[j].0 == cell {
                total += sorted[j].2.into();
                j += 1;
            }
            if total > 0 {
                for &(c, k, v) in &sorted[start..j] {
                    let v: u32 = v.into();
                    if v > 0 {
                        entries.push((c, k, v as f32 / total as f32));
                    }
                }
            } else if planes.explored[cell as usize] > 0 {
                entries.push((cell, background as u16, 1.0));
            }
        }
        ClassWeights {
            size: planes.frame.size,
            classes: background + 1,
            obstacle: planes.obstacle.iter().map(|&v| v as f32 / 255.0).collect(),
            explored: planes.explored.iter().map(|&v| v as f32 / 255.0).collect(),
            entries,
        }
    }

    /// Dense `(classes + 2) × h × w` crop at rows `r0..r0+h`, columns `c0..c0+w`
    /// (obstacle, explored, then one channel per class).
    pub fn dense_crop(&self, r0: usize, c0: usize, h: usize, w: usize) -> Vec<f32> {
        let plane = h * w;
        let mut out = self.planes_crop(self.classes, r0, c0, h, w);
        for (p, k, v) in self.entries_in(r0, c0, h, w) {
            out[(2 + k as usize) * plane + p] = v;
        }
        out
    }

    /// A `(channels + 2) × h × w` buffer holding the obstacle and explored planes of the crop,
    /// the other channels zero.
    fn planes_crop(&self, channels: usize, r0: usize, c0: usize, h: usize, w: usize) -> Vec<f32> {
        let plane = h * w;
        let mut out = vec![0f32; (channels + 2) * plane];
        for r in 0..h {
            for c in 0..w {
                let i = (r0 + r) * self.size + c0 + c;
                out[r * w + c] = self.obstacle[i];
                out[plane + r * w + c] = self.explored[i];
            }
        }
        out
    }

    /// Entries inside the crop as `(pixel in the crop, class, weight)`.
    fn entries_in(&self, r0: usize, c0: usize, h: usize, w: usize) -> impl Iterator<Item = (usize, u16, f32)> + '_ {
        self.entries.iter().filter_map(move |&(cell, k, v)| {
            let (r, c) = (cell as usize / self.size, cell as usize % self.size);
            (r >= r0 && r < r0 + h && c >= c0 && c < c0 + w).then(|| ((r - r0) * w + (c - c0), k, v))
        })
    }
}

/// Explicit Eq. 1 on a crop: `(C + 2) × h × w` with `table` the `[N + 1, C]` class embeddings
/// (N categories in map order, then `other`).
pub fn language_map(weights: &ClassWeights, table: &[f32], dim: usize, r0: usize, c0: usize, h: usize, w: usize) -> Vec<f32> {
    assert_eq!(table.len(), weights.classes * dim, "table must be [N + 1, C]");
    let plane = h * w;
    let mut out = weights.planes_crop(dim, r0, c0, h, w);
    for (p, k, v) in weights.entries_in(r0, c0, h, w) {
        let f = &table[k as usize * dim..(k as usize + 1) * dim];
        for (d, fd) in f.iter().enumerate() {
            out[(2 + d) * plane + p] += v * fd;
        }
    }
    out
}

/// Reference Eq. 1 straight from the categorical map, one cell at a time (for tests).
pub fn language_map_reference(map: &CategoricalMap, table: &[f32], dim: usize) -> Vec<f32> {
    let m = map.frame.size;
    let plane = m * m;
    let mut out = vec![0f32; (dim + 2) * plane];
    for cell in 0..plane {
        out[cell] = map.obstacle[cell] as f32 / 255.0;
        out[plane + cell] = map.explored[cell] as f32 / 255.0;
        let mut num = vec![0f32; dim];
        let mut den = 0f32;
        for k in 0..map.categories {
            let mi = map.semantic.get(&(cell as u32, k as u16)).copied().unwrap_or(0) as f32 / 255.0;
            for d in 0..dim {
                num[d] += mi * table[k * dim + d];
            }
            den += mi;
        }
        let feature: Vec<f32> = if den > 0.0 {
            num.iter().map(|v| v / den).collect()
        } else if map.explored[cell] > 0 {
            table[map.categories * dim..(map.categories + 1) * dim].to_vec()
        } else {
            vec![0.0; dim]
        };
        for d in 0..dim {
            out[(2 + d) * plane + cell] = feature[d];
        }
    }
    out
}

/// Folds a class-embedding table into patch weights: `W` is `[O, C + 2, P, P]` (obstacle,
/// explored, C features), `table` `[K, C]`; returns `W'` `[O, K + 2, P, P]` with
/// `W'[o, 2 + k] = Σ_c W[o, 2 + c] · table[k, c]` and the first two channels copied.
pub fn fold_patch_weights(w: &[f32], out_ch: usize, dim: usize, patch: usize, table: &[f32], classes: usize) -> Vec<f32> {
    let pp = patch * patch;
    assert_eq!(w.len(), out_ch * (dim + 2) * pp, "W must be [O, C + 2, P, P]");
    assert_eq!(table.len(), classes * dim, "table must be [K, C]");
    let mut out = vec![0f32; out_ch * (classes + 2) * pp];
    for o in 0..out_ch {
        let src = &w[o * (dim + 2) * pp..(o + 1) * (dim + 2) * pp];
        let dst = &mut out[o * (classes + 2) * pp..(o + 1) * (classes + 2) * pp];
        dst[..2 * pp].copy_from_slice(&src[..2 * pp]);
        for k in 0..classes {
            let f = &table[k * dim..(k + 1) * dim];
            let d = &mut dst[(2 + k) * pp..(3 + k) * pp];
            for (c, fc) in f.iter().enumerate() {
                let s = &src[(2 + c) * pp..(3 + c) * pp];
                for (x, y) in d.iter_mut().zip(s) {
                    *x += fc * y;
                }
            }
        }
    }
    out
}

/// Errors unless a map's encoder and the goal embeddings' encoder are the same.
pub fn check_same_encoder(map_encoder: &str, goal_encoder: &str, what: &Path) -> Result<()> {
    if map_encoder != goal_encoder {
        return Err(Error::format(what, format!("map features come from encoder {map_encoder:?} but goal embeddings from {goal_encoder:?}; embed goals with the map's encoder")));
    }
    Ok(())
}

/// Running-mean accumulator for vision maps (Eq. 2).
#[derive(Debug, Clone, PartialEq)]
pub struct VisionMapAccumulator {
    pub size: usize,
    pub dim: usize,
    pub encoder: String,
    /// `C × M × M` running means.
    pub mean: Vec<f32>,
    /// Points averaged per cell.
    pub count: Vec<u32>,
    pub obstacle: Vec<f32>,
    pub explored: Vec<f32>,
}

impl VisionMapAccumulator {
    pub fn new(size: usize, dim: usize, encoder: &str) -> Self {
        let n = size * size;
        VisionMapAccumulator { size, dim, encoder: encoder.into(), mean: vec![0.0; dim * n], count: vec![0; n], obstacle: vec![0.0; n], explored: vec![0.0; n] }
    }

    /// Adds one point feature `m_t` to `cell`: `M_t = (M_{t-1} N_{t-1} + m_t) / (N_{t-1} + 1)`.
    pub fn add(&mut self, cell: usize, feature: &[f32]) {
        self.add_sum(cell, feature, 1);
    }

    /// Adds `k` point features at once, given their sum: `M = (M N + Σ m) / (N + k)`, the
    /// running mean after `k` [`Self::add`]s (up to rounding).
    pub fn add_sum(&mut self, cell: usize, sum: &[f32], k: u32) {
        let n = self.size * self.size;
        let c = self.count[cell] as f32;
        let total = c + k as f32;
        for (d, f) in sum.iter().enumerate().take(self.dim) {
            let m = &mut self.mean[d * n + cell];
            *m = (*m * c + f) / total;
        }
        self.count[cell] += k;
        self.explored[cell] = 1.0;
    }

    /// The `(C + 2) × M × M` map (obstacle, explored, features).
    pub fn to_map(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity((self.dim + 2) * self.size * self.size);
        out.extend_from_slice(&self.obstacle);
        out.extend_from_slice(&self.explored);
        out.extend_from_slice(&self.mean);
        out
    }

    /// Saves as safetensors: `map` `[C + 2, M, M]` F32 with metadata `encoder`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let meta: std::collections::HashMap<String, String> = [("encoder".to_string(), self.encoder.clone())].into_iter().collect();
        let map = self.to_map();
        crate::io::write_atomic(path, &crate::io::f32_safetensors(&[("map", vec![self.dim + 2, self.size, self.size], &map)], Some(meta)))
    }
}

/// Eq. 2 from RGB-D frames: the producer of vision maps. Each frame's depth pixels are
/// back-projected through the toolkit's pinhole ([`crate::sim::sensor::back_project`]) and
/// binned into map cells as the categorical mapper bins its hits ([`CategoricalMap::integrate`]
/// makes the obstacle and explored planes, with the same thresholds, storey band and agent
/// footprint); every point that the mapper would label — inside the storey band and
/// `category_min` or more above the agent's feet, so not the floor — adds its pixel's feature
/// to its cell's running mean ([`VisionMapAccumulator::add`]).
#[derive(Debug, Clone)]
pub struct VisionMapper {
    pub map: crate::mapping::MapConfig,
    pub camera: crate::sim::sensor::CameraConfig,
    pub acc: VisionMapAccumulator,
    /// Obstacle and explored as the categorical mapper makes them (no categories).
    pub planes: CategoricalMap,
    scratch: crate::mapping::FrameCounts,
    /// Per frame: each touched cell's slot (`u32::MAX` = none), and the slots' feature sums,
    /// point counts and cells.
    slot: Vec<u32>,
    sums: Vec<f32>,
    points: Vec<u32>,
    cells: Vec<u32>,
}

impl VisionMapper {
    /// An empty map on `frame` for `dim`-d features from encoder `encoder`.
    pub fn new(frame: crate::mapping::MapFrame, map: crate::mapping::MapConfig, camera: crate::sim::sensor::CameraConfig, dim: usize, encoder: &str) -> Self {
        VisionMapper {
            map,
            camera,
            acc: VisionMapAccumulator::new(frame.size, dim, encoder),
            planes: CategoricalMap::new(frame, 0),
            scratch: Default::default(),
            slot: vec![u32::MAX; frame.size * frame.size],
            sums: Vec::new(),
            points: Vec::new(),
            cells: Vec::new(),
        }
    }

    /// Adds one frame: `features` row-major `fh × fw × dim` (a dense feature image, e.g. LSeg's
    /// per-pixel CLIP features; a depth pixel `(v, u)` reads feature pixel
    /// `(v·fh/H, u·fw/W)`, so a coarser feature grid is read nearest-lower), `depth`
    /// `H × W` z-depth in metres (the camera's size), the agent's `pose` and `level`. Returns
    /// the number of points that added a feature.
    ///
    /// # Errors
    /// A message naming the mismatch when a shape disagrees with the camera or the map, or a
    /// feature is NaN or infinite.
    pub fn update(&mut self, features: &[f32], fh: usize, fw: usize, depth: &[f32], pose: crate::sim::Pose, level: crate::mapping::Level) -> std::result::Result<usize, String> {
        let (w, h, dim) = (self.camera.width, self.camera.height, self.acc.dim);
        if depth.len() != w * h {
            return Err(format!("depth has {} values but the camera is {w}×{h} (width × height): pass a (height, width) depth image or set the camera's size", depth.len()));
        }
        if fh == 0 || fw == 0 || features.len() != fh * fw * dim {
            return Err(format!("features must be (height, width, {dim}) with {dim} the map's feature size; got {} values for {fh}×{fw}", features.len()));
        }
        if let Some(i) = features.iter().position(|v| !v.is_finite()) {
            return Err(format!("feature value {i} is {} (NaN or infinite)", features[i]));
        }
        let points = crate::sim::sensor::back_project(&self.camera, pose, level.feet, depth);
        let hits: Vec<crate::sim::sensor::Hit> = points.iter().map(|p| crate::sim::sensor::Hit { x: p.x, y: p.y, z: p.z, id: 0, depth: 0.0, pixel: p.pixel }).collect();
        self.planes.integrate(&self.map, self.camera.camera_height, &hits, &[], level, (pose.x, pose.z), &mut self.scratch);
        let frame = self.planes.frame;
        // The frame's points summed per cell first, then each cell's running mean updated once
        // (`add_sum`): the same mean as a point-by-point update, without touching all C
        // feature planes for every point.
        let mut added = 0;
        for p in &points {
            let Some(cell) = feature_cell(&frame, &self.map, level, p.x, p.y, p.z) else { continue };
            let (v, u) = (p.pixel as usize / w, p.pixel as usize % w);
            let (fv, fu) = (v * fh / h, u * fw / w);
            let at = (fv * fw + fu) * dim;
            let slot = match self.slot[cell as usize] {
                u32::MAX => {
                    let s = self.cells.len();
                    self.slot[cell as usize] = s as u32;
                    self.cells.push(cell);
                    self.points.push(0);
                    self.sums.resize((s + 1) * dim, 0.0);
                    s
                }
                s => s as usize,
            };
            for (acc, f) in self.sums[slot * dim..(slot + 1) * dim].iter_mut().zip(&features[at..at + dim]) {
                *acc += f;
            }
            self.points[slot] += 1;
            added += 1;
        }
        for (s, &cell) in self.cells.iter().enumerate() {
            self.acc.add_sum(cell as usize, &self.sums[s * dim..(s + 1) * dim], self.points[s]);
            self.slot[cell as usize] = u32::MAX;
        }
        self.cells.clear();
        self.points.clear();
        self.sums.clear();
        for (dst, &src) in self.acc.obstacle.iter_mut().zip(&self.planes.obstacle) {
            *dst = src as f32 / 255.0;
        }
        for (dst, &src) in self.acc.explored.iter_mut().zip(&self.planes.explored) {
            *dst = src as f32 / 255.0;
        }
        Ok(added)
    }

    /// The `(C + 2) × M × M` map (obstacle, explored, running means). With `background`, explored
    /// cells that no feature reached (floor, seen only from above the band) hold it — the
    /// `other` embedding, as Eq. 1 fills explored cells without a category.
    pub fn to_map(&self, background: Option<&[f32]>) -> Vec<f32> {
        let mut out = self.acc.to_map();
        if let Some(bg) = background {
            let n = self.acc.size * self.acc.size;
            for cell in 0..n {
                if self.acc.count[cell] == 0 && self.acc.explored[cell] > 0.0 {
                    for (d, v) in bg.iter().enumerate().take(self.acc.dim) {
                        out[(2 + d) * n + cell] = *v;
                    }
                }
            }
        }
        out
    }
}

/// The map cell a camera point at world `(x, y, z)` adds its feature to, if any: the rule of
/// [`CategoricalMap::integrate`] for category labels — inside the storey band and
/// `category_min` or more above the agent's feet (so not the floor), on the map. Every Eq. 2
/// producer ([`VisionMapper`], the evaluation's open-vocabulary sensor) bins by it, so a
/// feature map and a categorical map made from the same frames mark the same cells.
pub fn feature_cell(frame: &crate::mapping::MapFrame, map: &crate::mapping::MapConfig, level: crate::mapping::Level, x: f32, y: f32, z: f32) -> Option<u32> {
    if y < level.feet + map.category_min || !level.band.contains(y) {
        return None;
    }
    frame.cell_of(x, z)
}

/// Eq. 2 over a finite feature vocabulary, in sparse form: per cell, how many points of each
/// vocabulary entry (a row of a feature table `[K, C]`) it has received. When every point's
/// feature is a row of the table, the running mean of Eq. 2 is `Σ_k n_k f_k / Σ_k n_k` —
/// whatever the order of the points — so these counts are the vision map exactly, and
/// [`Self::class_weights`] hands it to the checkpoints' folded fast path (one fold of the table
/// per checkpoint instead of a dense `C`-channel patch embedding per query).
/// [`Self::dense_mean`] expands it for the explicit path and the tests.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FeatureCounts {
    /// Points per `(cell, entry)`.
    pub counts: std::collections::HashMap<(u32, u32), u32>,
    /// Points per cell (`N` of Eq. 2), row-major `M × M`.
    pub totals: Vec<u32>,
}

impl FeatureCounts {
    /// An empty map of `size × size` cells.
    pub fn new(size: usize) -> Self {
        FeatureCounts { counts: Default::default(), totals: vec![0; size * size] }
    }

    /// Adds `k` points of entry `entry` to `cell`.
    pub fn add(&mut self, cell: u32, entry: u32, k: u32) {
        *self.counts.entry((cell, entry)).or_default() += k;
        self.totals[cell as usize] += k;
    }

    /// The class weights `S` of the map (`entries` table rows, then `background` as class
    /// `entries`): each cell with points weighs its entries by their share of its points; an
    /// explored cell that no feature reached is weighted fully to the background, as Eq. 1 does
    /// with `other`; the obstacle and explored planes are `planes`' (the categorical mapper's).
    pub fn class_weights(&self, planes: &CategoricalMap, entries: usize) -> ClassWeights {
        assert_eq!(self.totals.len(), planes.frame.size * planes.frame.size, "feature counts and planes must share the map");
        let mut sorted: Vec<(u32, u16, u32)> = self.counts.iter().map(|(&(c, e), &k)| (c, e as u16, k)).collect();
        sorted.sort_unstable();
        ClassWeights::normalised(planes, entries, &sorted)
    }

    /// The running means `[C, M, M]` for feature table `table` `[K, C]` (zero where no point
    /// landed).
    pub fn dense_mean(&self, table: &[f32], dim: usize) -> Vec<f32> {
        let n = self.totals.len();
        let mut out = vec![0f32; dim * n];
        for (&(cell, e), &k) in &self.counts {
            let w = k as f32 / self.totals[cell as usize] as f32;
            for (d, f) in table[e as usize * dim..(e as usize + 1) * dim].iter().enumerate() {
                out[d * n + cell as usize] += w * f;
            }
        }
        out
    }
}

/// A `(C + 2) × M × M` feature map loaded from safetensors (tensor `map`, metadata `encoder`).
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureMap {
    pub channels: usize,
    pub size: usize,
    pub data: Vec<f32>,
    pub encoder: String,
}

impl FeatureMap {
    /// Loads and validates (square, ≥ 3 channels, finite, encoder recorded).
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = crate::io::read(path)?;
        let bad = |m: String| Error::format(path, m);
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let t = st.tensor("map").map_err(|_| bad("no `map` tensor".into()))?;
        let s = t.shape().to_vec();
        if t.dtype() != safetensors::Dtype::F32 || s.len() != 3 || s[1] != s[2] || s[0] < 3 {
            return Err(bad(format!("`map` must be F32 [C + 2, M, M], found {:?} {s:?}", t.dtype())));
        }
        let data = crate::io::f32_from_le(t.data());
        if data.iter().any(|v| !v.is_finite()) {
            return Err(bad("the map holds NaN or infinite values".into()));
        }
        let encoder =
            meta.metadata().as_ref().and_then(|m| m.get("encoder").cloned()).ok_or_else(|| bad("metadata `encoder` is missing: every map must record its encoder".into()))?;
        Ok(FeatureMap { channels: s[0], size: s[1], data, encoder })
    }
}

/// Class-embedding matrix `[N + 1, C]` for a vocabulary: its categories in map order, then `other`.
pub fn class_table(table: &super::EmbeddingTable, categories: &[String], other: &str) -> Result<Vec<f32>> {
    let mut out = Vec::with_capacity((categories.len() + 1) * table.dim);
    for name in categories.iter().map(String::as_str).chain([other]) {
        out.extend_from_slice(table.get(name)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::MapFrame;
    use rand::{RngExt, SeedableRng};

    fn random_map(seed: u64, size: usize, n: usize) -> CategoricalMap {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut m = CategoricalMap::new(MapFrame { center_x: 0.0, center_z: 0.0, size, cell: 0.05 }, n);
        for c in 0..size * size {
            if rng.random_bool(0.6) {
                m.explored[c] = rng.random_range(1..=255);
                if rng.random_bool(0.2) {
                    m.obstacle[c] = 255;
                }
                for _ in 0..rng.random_range(0..3) {
                    m.semantic.insert((c as u32, rng.random_range(0..n as u16)), rng.random_range(1..=255));
                }
            }
        }
        m
    }

    #[test]
    fn sparse_eq1_matches_the_per_cell_reference() {
        let (n, dim, size) = (6, 5, 24);
        let map = random_map(3, size, n);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let table: Vec<f32> = (0..(n + 1) * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let fast = language_map(&ClassWeights::from_map(&map), &table, dim, 0, 0, size, size);
        let slow = language_map_reference(&map, &table, dim);
        for (a, b) in fast.iter().zip(&slow) {
            assert!((a - b).abs() < 1e-5, "{a} vs {b}");
        }
    }

    /// Stride = kernel = P convolution, `x` `[Cin, H, W]`, `w` `[O, Cin, P, P]` → `[O, H/P, W/P]`.
    fn patch_conv(x: &[f32], cin: usize, h: usize, wd: usize, w: &[f32], o: usize, p: usize) -> Vec<f32> {
        let (ho, wo) = (h / p, wd / p);
        let mut out = vec![0f32; o * ho * wo];
        for oc in 0..o {
            for i in 0..ho {
                for j in 0..wo {
                    let mut s = 0f32;
                    for c in 0..cin {
                        for a in 0..p {
                            for b in 0..p {
                                s += x[c * h * wd + (i * p + a) * wd + j * p + b] * w[((oc * cin + c) * p + a) * p + b];
                            }
                        }
                    }
                    out[(oc * ho + i) * wo + j] = s;
                }
            }
        }
        out
    }

    #[test]
    fn folded_patch_embedding_equals_the_explicit_language_map_path() {
        let (n, dim, size, p, o) = (7, 12, 32, 8, 5);
        let map = random_map(11, size, n);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let table: Vec<f32> = (0..(n + 1) * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let w: Vec<f32> = (0..o * (dim + 2) * p * p).map(|_| rng.random_range(-0.1..0.1)).collect();
        let s = ClassWeights::from_map(&map);
        let explicit = patch_conv(&language_map(&s, &table, dim, 0, 0, size, size), dim + 2, size, size, &w, o, p);
        let folded_w = fold_patch_weights(&w, o, dim, p, &table, n + 1);
        let folded = patch_conv(&s.dense_crop(0, 0, size, size), n + 3, size, size, &folded_w, o, p);
        for (a, b) in explicit.iter().zip(&folded) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
    }

    #[test]
    fn warping_a_language_map_equals_the_language_map_of_warped_class_weights() {
        use crate::embed::warp::{Warp, warp_dense, warp_inputs};
        let (n, dim, size) = (5, 4, 40);
        let map = random_map(21, size, n);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let table: Vec<f32> = (0..(n + 1) * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let s = ClassWeights::from_map(&map);
        let lm = language_map(&s, &table, dim, 0, 0, size, size);
        for warp in [
            Warp { crop: 16, center: (20.0, 20.0), angle: 0.0, flip_h: false, flip_v: false, scale: 2.0 },
            Warp { crop: 24, center: (9.0, 31.0), angle: 0.6, flip_h: true, flip_v: false, scale: 1.0 },
        ] {
            let dense = warp_dense(&lm, dim + 2, size, &warp);
            let w = warp_inputs(&s, &warp);
            let plane = warp.crop * warp.crop;
            for p in 0..plane {
                assert!((dense[p] - w[p]).abs() < 1e-5 && (dense[plane + p] - w[plane + p]).abs() < 1e-5);
                for d in 0..dim {
                    let want: f32 = (0..=n).map(|k| w[(2 + k) * plane + p] * table[k * dim + d]).sum();
                    assert!((dense[(2 + d) * plane + p] - want).abs() < 1e-4, "pixel {p} dim {d}: {} vs {want}", dense[(2 + d) * plane + p]);
                }
            }
        }
    }

    #[test]
    fn sparse_eq2_over_a_feature_vocabulary_equals_the_running_mean_frame_by_frame() {
        let (size, dim, k) = (12, 5, 7);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let table: Vec<f32> = (0..k * dim).map(|_| rng.random_range(-1.0..1.0)).collect();
        let mut counts = FeatureCounts::new(size);
        let mut reference = VisionMapAccumulator::new(size, dim, "test");
        for _frame in 0..30 {
            // a frame's points: (cell, entry), summed per cell before the running mean is updated
            let mut per_cell: std::collections::BTreeMap<usize, (Vec<f32>, u32)> = Default::default();
            for _ in 0..rng.random_range(0..40) {
                let (cell, e) = (rng.random_range(0..size * size), rng.random_range(0..k));
                counts.add(cell as u32, e as u32, 1);
                let s = per_cell.entry(cell).or_insert((vec![0.0; dim], 0));
                s.0.iter_mut().zip(&table[e * dim..(e + 1) * dim]).for_each(|(a, f)| *a += f);
                s.1 += 1;
            }
            for (cell, (sum, n)) in per_cell {
                reference.add_sum(cell, &sum, n);
            }
        }
        let mean = counts.dense_mean(&table, dim);
        for (a, b) in mean.iter().zip(&reference.mean) {
            assert!((a - b).abs() < 1e-4, "{a} vs {b}");
        }
        assert_eq!(counts.totals, reference.count);
        // as class weights: the same map through Eq. 1's explicit path, empty explored cells `other`
        let mut planes = CategoricalMap::new(MapFrame { center_x: 0.0, center_z: 0.0, size, cell: 0.05 }, 0);
        for c in 0..size * size {
            planes.explored[c] = if reference.count[c] > 0 || c % 3 == 0 { 255 } else { 0 };
        }
        let other: Vec<f32> = (0..dim).map(|d| d as f32).collect();
        let full: Vec<f32> = table.iter().copied().chain(other.iter().copied()).collect();
        let w = counts.class_weights(&planes, k);
        let lm = language_map(&w, &full, dim, 0, 0, size, size);
        let n = size * size;
        for c in 0..n {
            for d in 0..dim {
                let want = if reference.count[c] > 0 { reference.mean[d * n + c] } else if planes.explored[c] > 0 { other[d] } else { 0.0 };
                assert!((lm[(2 + d) * n + c] - want).abs() < 1e-4, "cell {c} dim {d}");
            }
        }
    }

    #[test]
    fn eq2_running_mean_equals_the_direct_mean() {
        let mut acc = VisionMapAccumulator::new(4, 3, "lseg-vit-l16");
        let feats = [[1.0f32, 2.0, 3.0], [3.0, 0.0, -1.0], [2.0, 4.0, 1.0]];
        for f in &feats {
            acc.add(5, f);
        }
        let n = 16;
        for d in 0..3 {
            let direct = feats.iter().map(|f| f[d]).sum::<f32>() / 3.0;
            assert!((acc.mean[d * n + 5] - direct).abs() < 1e-6);
        }
        assert_eq!(acc.count[5], 3);
        let mut batched = VisionMapAccumulator::new(4, 3, "lseg-vit-l16");
        batched.add(5, &feats[0]);
        batched.add_sum(5, &[5.0, 4.0, 0.0], 2);
        for d in 0..3 {
            assert!((batched.mean[d * n + 5] - acc.mean[d * n + 5]).abs() < 1e-6);
        }
        assert_eq!(batched.count[5], 3);
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("v.safetensors");
        acc.save(&p).unwrap();
        let m = FeatureMap::load(&p).unwrap();
        assert_eq!((m.channels, m.size, m.encoder.as_str()), (5, 4, "lseg-vit-l16"));
        assert_eq!(m.data, acc.to_map());
        assert!(check_same_encoder(&m.encoder, "sentence-transformers/all-MiniLM-L6-v2", &p).unwrap_err().to_string().contains("encoder"));
    }
}
