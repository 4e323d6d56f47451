//! Training samples: goal choice (federated: one goal per sample among the categories its target
//! holds), PEANUT's target, open-vocabulary exclusion, and augmentation (random crop, flips,
//! rotation) applied identically to input and target in the class-weight space, before the
//! (folded) embedding.

use std::f32::consts::PI;

use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use std::collections::HashMap;

use rayon::prelude::*;

use super::DataConfig;
use crate::embed::langmap::ClassWeights;
pub use crate::embed::warp::{Warp, warp_inputs, warp_nearest, warp_nearest_by, warp_sparse};
use crate::mapping::CategoricalMap;
use crate::model::{ModelConfig, ROOM_TYPES};
use crate::scene::{RegionGrid, RegionLookup};
use crate::store::Dataset;
use crate::store::{EpisodeMaps, SampleRef};
use crate::{Error, Result};

/// What every sample of a run is prepared with besides its config: the categories removed from
/// the inputs (`data.exclude`) and, with `data.target_room` or `model.room_head`, the floor
/// regions of the dataset's scenes (and for the room head their room types).
#[derive(Debug, Clone, Default)]
pub struct SampleSetup {
    pub excluded: Vec<bool>,
    /// Floor regions by scene id (empty unless `data.target_room > 0` or `model.room_head`).
    pub rooms: HashMap<String, RegionGrid>,
    /// Room-type label (index into [`ROOM_TYPES`] + 1) by region, by scene id, from the
    /// procedural houses' layouts (empty unless `model.room_head`).
    pub room_types: HashMap<String, HashMap<i16, u8>>,
}

/// The rooms of one sample's map cells ([`SampleSetup::cell_rooms`]), looked up on demand
/// (a sample reads only its crop's cells).
#[derive(Debug, Clone)]
pub struct CellRooms<'a> {
    /// Floor region of every map cell (`-1`: none).
    pub regions: RegionLookup<'a>,
    /// Room-type label by region (index into [`ROOM_TYPES`] + 1; a region not listed, or
    /// `-1`, is 0: no room or an unknown type), when the scene has a layout and the model a
    /// room head.
    pub labels: Option<&'a HashMap<i16, u8>>,
}

impl SampleSetup {
    /// The setup for `cfg` on `ds`: with `data.target_room > 0` or `model.room_head` every
    /// scene of the dataset is loaded for its floor regions (in parallel), with the room head
    /// also its layout's room types; one that fails is reported and its samples get no room
    /// target or labels; none loading is an error.
    pub fn load(cfg: &super::TrainConfig, ds: &Dataset, excluded: Vec<bool>, vocab: &crate::vocab::Vocabulary) -> Result<Self> {
        let head = cfg.model.room_head;
        if cfg.data.target_room <= 0.0 && !head {
            return Ok(SampleSetup { excluded, ..Default::default() });
        }
        let what = if head { "model.room_head" } else { "data.target_room" };
        type Loaded = (RegionGrid, Option<HashMap<i16, u8>>);
        let load = |s: &crate::store::SceneEntry| -> Result<Loaded> {
            let (src, scene) = ds.load_scene(s, vocab)?;
            let types = match src.glb.parent() {
                Some(dir) if head => crate::scene::regions::read_room_types(dir)?
                    .map(|t| t.into_iter().map(|(r, ty)| (r.clamp(-1, i16::MAX as i32) as i16, ROOM_TYPES.iter().position(|&k| k == ty).map_or(0, |k| k as u8 + 1))).collect()),
                _ => None,
            };
            Ok((RegionGrid::of(&scene), types))
        };
        let loaded: Vec<(String, Result<Loaded>)> = ds.manifest.scenes.par_iter().filter(|s| s.status == "ok").map(|s| (s.id.clone(), load(s))).collect();
        let mut setup = SampleSetup { excluded, ..Default::default() };
        let mut failed = Vec::new();
        for (id, grid) in loaded {
            match grid {
                Ok((g, types)) => {
                    if let Some(t) = types {
                        setup.room_types.insert(id.clone(), t);
                    }
                    setup.rooms.insert(id, g);
                }
                Err(e) => {
                    eprintln!("fit: {what}: scene {id} does not load, its samples get no room target: {e}");
                    failed.push(id);
                }
            }
        }
        if setup.rooms.is_empty() {
            return Err(Error::format(
                ds.root.join("manifest.json"),
                format!("{what} needs the dataset's scenes, and none of them loads ({} failed); set {what} off", failed.len()),
            ));
        }
        if head && setup.room_types.is_empty() {
            return Err(Error::format(
                ds.root.join("manifest.json"),
                "model.room_head learns room types from procedural houses' <id>.layout.json, and no scene of this dataset has one (real HM3DSem scenes have no room types): set model.room_head = false",
            ));
        }
        Ok(setup)
    }

    /// The floor region (and room-type label) of every cell of sample `s`'s maps, if its
    /// scene's regions are loaded.
    pub fn cell_rooms(&self, ds: &Dataset, s: SampleRef, maps: &EpisodeMaps) -> Option<CellRooms<'_>> {
        let scene = &ds.manifest.episodes.get(s.episode)?.scene;
        Some(CellRooms { regions: self.rooms.get(scene)?.lookup(maps.frame), labels: self.room_types.get(scene) })
    }
}

/// Where targets come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TargetKind {
    /// PEANUT: the goal's channel of the episode's final map × (1 − explored at input time).
    Final,
    /// The full-scene ground-truth map × (1 − explored at input time).
    FullScene,
    /// Diagnosis (a copy task): the goal's cells **in the input map**, dilated by half a patch,
    /// the goal drawn among the categories the input shows inside the crop. The target is a
    /// deterministic function of the input; learning it needs the goal-conditioning path
    /// (FiLM) to match the goal embedding with the map's class embeddings.
    VisibleGoal,
    /// Diagnosis (the goal-agnostic copy task): the cells of **every** category in the input
    /// map, dilated like [`TargetKind::VisibleGoal`]. It exercises the spatial path (patch
    /// embedding → transformer → decoder) without the goal.
    VisibleAny,
}

impl TargetKind {
    /// The copy tasks: targets taken from the input map itself (dilated), explored cells included.
    pub fn is_visible(self) -> bool {
        matches!(self, TargetKind::VisibleGoal | TargetKind::VisibleAny)
    }
}

/// Which categories a sample's goal is drawn from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalChoice {
    /// PEANUT: any category the target holds inside the crop where the input is unexplored,
    /// goals already partly on the input map included.
    #[default]
    Any,
    /// Only categories the input map does not show inside the crop (ours). In closed loop a goal
    /// in view is found by the detector, so only the others need a prediction; with `Any`,
    /// extending an object's visible cells into its hidden rest dominates the loss.
    NotInView,
}

/// Augmentation settings (paper Sec. 4.2: random crop 960 → 720, flips, rotations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AugmentConfig {
    pub flip: bool,
    /// Rotation by an angle uniform in [−180°, 180°) about the crop centre.
    pub rotate: bool,
    /// Random crop offset; `false` = centre crop.
    pub random_crop: bool,
}

impl Default for AugmentConfig {
    fn default() -> Self {
        AugmentConfig { flip: true, rotate: true, random_crop: true }
    }
}

/// A prepared sample: obstacle and explored planes `[2, c, c]`, the class weights as sparse
/// `(pixel, class, weight)` entries (N categories, then `other`), target `[c, c]`, the goal,
/// and with room labels ([`CellRooms::labels`]) the room-type label of every pixel `[c, c]`
/// (empty without).
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    pub planes: Vec<f32>,
    pub entries: Vec<(u32, u16, f32)>,
    pub target: Vec<f32>,
    pub goal: u16,
    pub rooms: Vec<u8>,
}

/// Training's random warp (the evaluation's is the fixed centre crop of [`Warp`]).
impl Warp {
    /// Samples a warp for a map of side `size`: the crop is centred on `anchor` (row, col in map
    /// pixels: the agent's cell when the snapshot was taken, as the evaluator's window is), moved
    /// by up to ±crop/6 per axis when `random_crop` (the paper's 960 → 720 random crop, Sec. 4.2,
    /// is ±120 px about an agent that starts at the map centre), and kept inside the map.
    pub fn sample(rng: &mut ChaCha8Rng, size: usize, crop: usize, anchor: (f32, f32), aug: &AugmentConfig) -> Warp {
        Self::sample_strided(rng, size, crop, 1, anchor, aug)
    }

    /// [`Self::sample`] for a model that reads every `stride`-th map cell: the window, its
    /// jitter and the room kept inside the map are `crop × stride` map cells.
    pub fn sample_strided(rng: &mut ChaCha8Rng, size: usize, crop: usize, stride: usize, anchor: (f32, f32), aug: &AugmentConfig) -> Warp {
        let h = (crop * stride).min(size) as f32 / 2.0;
        let jitter = (crop * stride) as f32 / 6.0;
        let mut center = anchor;
        if aug.random_crop && jitter > 0.0 {
            center.0 += rng.random_range(-jitter..=jitter);
            center.1 += rng.random_range(-jitter..=jitter);
        }
        let keep_inside = |v: f32| v.clamp(h, size as f32 - h);
        Warp {
            crop,
            center: (keep_inside(center.0), keep_inside(center.1)),
            angle: if aug.rotate { rng.random_range(-PI..PI) } else { 0.0 },
            flip_h: aug.flip && rng.random_bool(0.5),
            flip_v: aug.flip && rng.random_bool(0.5),
            scale: stride as f32,
        }
    }
}

/// Half the patch of the paper's model (16 px), capped for tiny crops: the copy task's dilation.
fn crop_patch_half(crop: usize) -> usize {
    8.min(crop / 8)
}

/// Max filter of radius `r` (square window) over an `m × m` plane.
fn dilate_max(plane: &[f32], m: usize, r: usize) -> Vec<f32> {
    let pass = |src: &[f32], horizontal: bool| {
        let mut dst = src.to_vec();
        for (i, &v) in src.iter().enumerate() {
            if v == 0.0 {
                continue;
            }
            let (row, col) = (i / m, i % m);
            let (lo, hi) = if horizontal { (col.saturating_sub(r), (col + r).min(m - 1)) } else { (row.saturating_sub(r), (row + r).min(m - 1)) };
            for j in lo..=hi {
                let t = if horizontal { row * m + j } else { j * m + col };
                dst[t] = dst[t].max(v);
            }
        }
        dst
    };
    pass(&pass(plane, true), false)
}

/// Raises every unexplored cell of `plane` (`m × m`) within `radius` cells of cell `c` to at
/// least `v` ([`super::DataConfig::target_radius`]).
fn widen(plane: &mut [f32], m: usize, c: usize, radius: isize, v: f32, explored: &[u8]) {
    let (r0, c0) = ((c / m) as isize, (c % m) as isize);
    for dr in -radius..=radius {
        let r = r0 + dr;
        let half = ((radius * radius - dr * dr) as f64).sqrt() as isize;
        if r < 0 || r >= m as isize {
            continue;
        }
        for col in (c0 - half).max(0)..=(c0 + half).min(m as isize - 1) {
            let i = r as usize * m + col as usize;
            if explored[i] == 0 && plane[i] < v {
                plane[i] = v;
            }
        }
    }
}

/// Raises the unexplored cells of every floor region that holds one of `goal`'s cells in
/// `source` to at least `v` ([`super::DataConfig::target_room`]).
fn widen_to_rooms(plane: &mut [f32], source: &CategoricalMap, goal: u16, regions: &RegionLookup, explored: &[u8], v: f32) {
    let mut rooms: Vec<i16> = source.semantic.iter().filter(|&(&(_, k), &w)| k == goal && w > 0).map(|(&(c, _), _)| regions.at(c as usize)).filter(|&r| r >= 0).collect();
    rooms.sort_unstable();
    rooms.dedup();
    if rooms.is_empty() {
        return;
    }
    for (i, p) in plane.iter_mut().enumerate() {
        if explored[i] == 0 && *p < v && rooms.binary_search(&regions.at(i)).is_ok() {
            *p = v;
        }
    }
}

/// Removes `excluded` categories from a map (open-vocabulary setting): their cells become `other`.
pub fn exclude_categories(map: &CategoricalMap, excluded: &[bool]) -> CategoricalMap {
    let mut m = map.clone();
    m.semantic.retain(|&(_, k), _| !excluded.get(k as usize).copied().unwrap_or(false));
    m
}

/// Prepares sample `s` of `maps` with its own RNG (deterministic per sample, epoch and seed).
/// `rooms` (the rooms of every map cell, [`SampleSetup::cell_rooms`]) is needed for
/// `data.target_room` and the room head's labels only; without it the sample gets neither.
pub fn prepare(maps: &EpisodeMaps, s: SampleRef, model: &ModelConfig, data: &DataConfig, excluded: &[bool], rooms: Option<&CellRooms>, rng: &mut ChaCha8Rng) -> Prepared {
    let (target, aug, crop, stride) = (data.target, &data.augment, model.crop, model.input_stride);
    let input = &maps.snapshots[s.snapshot];
    let source = match target {
        TargetKind::Final => maps.snapshots.last().expect("a record has its final map"),
        TargetKind::FullScene => &maps.ground_truth,
        TargetKind::VisibleGoal | TargetKind::VisibleAny => input,
    };
    let visible = target.is_visible();
    let m = input.frame.size;
    let anchor = maps.agent_cell(s.snapshot).map_or((m as f32 / 2.0, m as f32 / 2.0), |c| ((c / m) as f32, (c % m) as f32));
    let warp = Warp::sample_strided(rng, m, crop, stride, anchor, aug);
    // Goal: a category (not excluded) present in the target inside the crop where the input is
    // unexplored (federated: one goal per sample among the categories its target holds).
    let sources = warp.sources();
    let in_crop = |c: u32| sources.covers(c as usize / m, c as usize % m);
    let mut present: Vec<u16> = source
        .semantic
        .iter()
        .filter(|&(&(c, k), &v)| v > 0 && (visible || input.explored[c as usize] == 0) && !excluded.get(k as usize).copied().unwrap_or(false))
        .filter(|&(&(c, _), _)| in_crop(c))
        .map(|(&(_, k), _)| k)
        .collect();
    present.sort_unstable();
    present.dedup();
    if data.goals == GoalChoice::NotInView {
        let mut in_view: Vec<u16> = input.semantic.iter().filter(|&(&(c, _), &v)| v > 0 && in_crop(c)).map(|(&(_, k), _)| k).collect();
        in_view.sort_unstable();
        in_view.dedup();
        present.retain(|k| in_view.binary_search(k).is_err());
    }
    let goal = if present.is_empty() {
        // nothing left to find: a negative example for a random allowed category
        let allowed: Vec<u16> = (0..maps.categories as u16).filter(|&k| !excluded.get(k as usize).copied().unwrap_or(false)).collect();
        allowed[rng.random_range(0..allowed.len())]
    } else {
        present[rng.random_range(0..present.len())]
    };
    let mut plane = vec![0f32; m * m];
    let radius = (data.target_radius / input.frame.cell as f64).round() as isize;
    for (&(c, k), &v) in &source.semantic {
        let wanted = k == goal || (target == TargetKind::VisibleAny && !excluded.get(k as usize).copied().unwrap_or(false));
        if wanted && radius > 0 {
            widen(&mut plane, m, c as usize, radius, v as f32 / 255.0, &input.explored);
        } else if wanted && (visible || input.explored[c as usize] == 0) {
            plane[c as usize] = v as f32 / 255.0;
        }
    }
    if let Some(r) = rooms.filter(|_| data.target_room > 0.0) {
        widen_to_rooms(&mut plane, source, goal, &r.regions, &input.explored, data.target_room as f32);
    }
    if visible {
        plane = dilate_max(&plane, m, crop_patch_half(crop) * stride);
    } else if stride > 1 {
        // the nearest warp reads one cell of each stride × stride block: a small goal must not
        // fall between the cells it reads
        plane = dilate_max(&plane, m, stride / 2);
    }
    // the goal shown as `other`, as an unseen goal is (the draw only when hiding is on, so
    // other configs keep their samples)
    let mut removed = excluded.to_vec();
    if data.hide_goal > 0.0 && rng.random_bool(data.hide_goal) {
        removed.resize(removed.len().max(maps.categories), false);
        removed[goal as usize] = true;
    }
    let weights = ClassWeights::from_map(&exclude_categories(input, &removed));
    let (planes, entries) = warp_sparse(&weights, &warp);
    let rooms = match rooms.filter(|_| model.room_head).and_then(|r| Some((&r.regions, r.labels?))) {
        Some((regions, labels)) => warp_nearest_by(m, &warp, |cell| labels.get(&regions.at(cell)).copied().unwrap_or(0)),
        None => Vec::new(),
    };
    Prepared { planes, entries, target: warp_nearest(&plane, m, &warp), goal, rooms }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::MapFrame;
    use rand::SeedableRng;

    #[test]
    fn sparse_warp_equals_dense_warp() {
        let m = 40;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.05 };
        let mut map = CategoricalMap::new(frame, 3);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for c in 0..m * m {
            if rng.random_bool(0.5) {
                map.explored[c] = 200;
                if rng.random_bool(0.3) {
                    map.semantic.insert((c as u32, rng.random_range(0..3)), 255);
                }
            }
        }
        let s = ClassWeights::from_map(&map);
        let w = Warp::sample(&mut rng, m, 24, (20.0, 20.0), &AugmentConfig::default());
        // reference: per output pixel, bilinear interpolation of the dense class planes
        let (planes, entries) = warp_sparse(&s, &w);
        let dense_src = s.dense_crop(0, 0, m, m);
        let plane = 24 * 24;
        let mut rebuilt = vec![0f32; (s.classes + 2) * plane];
        rebuilt[..2 * plane].copy_from_slice(&planes);
        for (p, k, v) in entries {
            rebuilt[(2 + k as usize) * plane + p as usize] += v;
        }
        for ch in 0..s.classes + 2 {
            for r in 0..24 {
                for c in 0..24 {
                    let (sy, sx) = w.source(r, c);
                    let (y0, x0) = (sy.floor(), sx.floor());
                    let (fy, fx) = (sy - y0, sx - x0);
                    let mut v = 0f32;
                    for (dy, dx, wt) in [(0, 0, (1.0 - fy) * (1.0 - fx)), (0, 1, (1.0 - fy) * fx), (1, 0, fy * (1.0 - fx)), (1, 1, fy * fx)] {
                        let (yy, xx) = (y0 as i64 + dy, x0 as i64 + dx);
                        if yy >= 0 && xx >= 0 && yy < m as i64 && xx < m as i64 {
                            v += wt * dense_src[ch * m * m + yy as usize * m + xx as usize];
                        }
                    }
                    assert!((v - rebuilt[ch * plane + r * 24 + c]).abs() < 1e-5, "channel {ch} pixel {r},{c}");
                }
            }
        }
    }

    #[test]
    fn covers_agrees_with_the_nearest_warp_except_on_the_crop_border() {
        // Every cell that lands in the crop is covered; without rotation the converse holds too
        // (a rotated nearest-neighbour grid skips some source cells inside the crop).
        let (m, crop) = (80, 32);
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        for i in 0..600 {
            let anchor = (rng.random_range(0.0..m as f32), rng.random_range(0.0..m as f32));
            let rotate = i % 2 == 0;
            let w = Warp::sample(&mut rng, m, crop, anchor, &AugmentConfig { rotate, ..Default::default() });
            let (r, c) = (rng.random_range(1..m - 1), rng.random_range(1..m - 1));
            let mut plane = vec![0f32; m * m];
            plane[r * m + c] = 1.0;
            let lands = warp_nearest(&plane, m, &w).iter().any(|&v| v > 0.0);
            let border = (0..9).any(|k| w.covers(r + k / 3 - 1, c + k % 3 - 1) != w.covers(r, c));
            let agrees = if rotate { !lands || w.covers(r, c) } else { lands == w.covers(r, c) };
            assert!(agrees || border, "cell {r},{c} lands {lands} for {w:?}");
        }
    }

    #[test]
    fn the_crop_is_centred_on_the_agent_and_stays_inside_the_map() {
        let m = 100;
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let still = AugmentConfig { flip: false, rotate: false, random_crop: false };
        assert_eq!(Warp::sample(&mut rng, m, 40, (30.0, 60.0), &still).center, (30.0, 60.0));
        // near the edge the crop is pushed back inside
        assert_eq!(Warp::sample(&mut rng, m, 40, (5.0, 98.0), &still).center, (20.0, 80.0));
        for _ in 0..100 {
            let w = Warp::sample(&mut rng, m, 60, (50.0, 50.0), &AugmentConfig::default());
            assert!((w.center.0 - 50.0).abs() <= 10.0 && (w.center.1 - 50.0).abs() <= 10.0, "{w:?}");
        }
    }

    #[test]
    fn a_marked_cell_moves_with_its_label() {
        // input: one explored cell with category 2; target: the same cell marked.
        let m = 64;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.05 };
        let mut map = CategoricalMap::new(frame, 4);
        let cell = 20 * m + 37;
        map.explored[cell] = 255;
        map.semantic.insert((cell as u32, 2), 255);
        let s = ClassWeights::from_map(&map);
        let mut plane = vec![0f32; m * m];
        plane[cell] = 1.0;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..50 {
            let w = Warp::sample(&mut rng, m, 48, (32.0, 32.0), &AugmentConfig::default());
            let input = warp_inputs(&s, &w);
            let target = warp_nearest(&plane, m, &w);
            let plane_len = 48 * 48;
            let cat = &input[(2 + 2) * plane_len..(3 + 2) * plane_len];
            match target.iter().position(|&v| v > 0.0) {
                Some(t) => {
                    // the category's bilinear footprint covers the target pixel
                    assert!(cat[t] > 0.0, "target pixel {t} has no input category weight");
                    let (best, _) = cat.iter().enumerate().fold((0, 0f32), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
                    let (tr, tc, br, bc) = (t / 48, t % 48, best / 48, best % 48);
                    assert!(tr.abs_diff(br) <= 1 && tc.abs_diff(bc) <= 1, "input peak {best} vs target {t}");
                }
                None => assert!(cat.iter().all(|&v| v < 0.5), "label left the crop but the input kept it"),
            }
        }
    }

    /// An episode of one input snapshot: `input`, then `last` as the final map and the ground
    /// truth, the agent at the origin.
    fn one_input_episode(input: CategoricalMap, last: CategoricalMap) -> EpisodeMaps {
        let (frame, categories) = (input.frame, input.categories);
        EpisodeMaps {
            frame,
            categories,
            steps: vec![0, 1],
            snapshots: vec![input, last.clone()],
            ground_truth: last,
            trajectory: vec![crate::sim::Pose { x: 0.0, z: 0.0, heading: 0.0 }],
        }
    }

    /// A 64 × 64 map of `categories` classes whose left half is explored: `(m, map)`.
    fn half_explored(categories: usize) -> (usize, CategoricalMap) {
        let m = 64;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.05 };
        let mut input = CategoricalMap::new(frame, categories);
        for r in 0..m {
            for c in 0..m / 2 {
                input.explored[r * m + c] = 255;
            }
        }
        (m, input)
    }

    /// An input showing categories 0 and 1 in the explored half, a final map that adds hidden
    /// cells of 0 (the rest of an object in view) and of 2 (an object not in view): with
    /// `not_in_view` goals are only ever 2, with `any` both 0 and 2 come up.
    #[test]
    fn not_in_view_goals_are_never_categories_the_input_shows() {
        let (m, mut input) = half_explored(4);
        input.semantic.insert(((30 * m + 20) as u32, 0), 255);
        input.semantic.insert(((34 * m + 10) as u32, 1), 255);
        let mut last = input.clone();
        last.semantic.insert(((30 * m + 40) as u32, 0), 255);
        last.semantic.insert(((36 * m + 44) as u32, 2), 255);
        let maps = one_input_episode(input, last);
        let still = AugmentConfig { flip: false, rotate: false, random_crop: false };
        let goals = |choice: GoalChoice| {
            let data = DataConfig { goals: choice, augment: still, ..DataConfig::default() };
            let mut seen = std::collections::BTreeSet::new();
            for seed in 0..40 {
                let model = ModelConfig { crop: 48, ..ModelConfig::default() };
                let p = prepare(&maps, SampleRef { episode: 0, snapshot: 0 }, &model, &data, &[false; 4], None, &mut ChaCha8Rng::seed_from_u64(seed));
                // the target holds the goal's hidden cells, never nothing when the goal is 0 or 2
                assert!(p.target.iter().any(|&v| v > 0.0) || ![0, 2].contains(&p.goal), "goal {}", p.goal);
                seen.insert(p.goal);
            }
            seen
        };
        assert_eq!(goals(GoalChoice::NotInView), [2].into());
        assert_eq!(goals(GoalChoice::Any), [0, 2].into());
    }

    /// `hide_goal = 1`: the goal's visible cells reach the input as `other` (as an unseen goal's
    /// do), with the same crop, goal and target as without hiding; other categories stay.
    #[test]
    fn hidden_goals_are_other_on_the_input_and_keep_their_target() {
        let (m, mut input) = half_explored(3);
        for r in 28..32 {
            input.semantic.insert(((r * m + 30) as u32, 0), 255);
            input.semantic.insert(((r * m + 24) as u32, 1), 255);
        }
        let mut last = input.clone();
        last.semantic.insert(((30 * m + 34) as u32, 0), 255);
        let maps = one_input_episode(input, last);
        let model = ModelConfig { crop: 48, ..ModelConfig::default() };
        let shown = DataConfig { augment: AugmentConfig { rotate: false, ..AugmentConfig::default() }, ..DataConfig::default() };
        let hidden = DataConfig { hide_goal: 1.0, ..shown.clone() };
        let other = 3u16;
        for seed in 0..10 {
            let sample = SampleRef { episode: 0, snapshot: 0 };
            let a = prepare(&maps, sample, &model, &shown, &[false; 3], None, &mut ChaCha8Rng::seed_from_u64(seed));
            let b = prepare(&maps, sample, &model, &hidden, &[false; 3], None, &mut ChaCha8Rng::seed_from_u64(seed));
            assert_eq!(a.goal, 0, "the only hidden goal");
            assert_eq!((a.goal, &a.target, &a.planes), (b.goal, &b.target, &b.planes));
            let mass = |p: &Prepared, k: u16| p.entries.iter().filter(|e| e.1 == k).map(|e| e.2).sum::<f32>();
            assert!(mass(&a, 0) > 1.0 && mass(&b, 0) == 0.0, "the goal's cells are hidden");
            assert!((mass(&b, other) - mass(&a, other) - mass(&a, 0)).abs() < 1e-3, "and become other");
            assert!((mass(&a, 1) - mass(&b, 1)).abs() < 1e-6 && mass(&b, 1) > 1.0, "other categories stay");
        }
    }

    /// With `input_stride = 2` the crop reads every second map cell around the agent: a one-cell
    /// hidden goal still reaches the target (the target is max-filtered before the nearest
    /// warp), at the output pixel half its offset from the agent, and a visible category's input
    /// weight lands there too.
    #[test]
    fn a_strided_crop_keeps_a_one_cell_goal_at_half_its_offset() {
        let m = 96;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.05 };
        let mut input = CategoricalMap::new(frame, 3);
        for c in 0..m * m {
            input.explored[c] = if c % m < m / 2 { 255 } else { 0 };
        }
        let agent = frame.cell_of(0.0, 0.0).unwrap() as usize;
        let (ar, ac) = (agent / m, agent % m);
        let visible = (ar - 20) * m + ac - 30;
        input.semantic.insert((visible as u32, 2), 255);
        let mut last = input.clone();
        let hidden = (ar + 17) * m + ac + 33;
        last.semantic.insert((hidden as u32, 1), 255);
        let maps = one_input_episode(input, last);
        let data = DataConfig { augment: AugmentConfig { flip: false, rotate: false, random_crop: false }, ..DataConfig::default() };
        let model = ModelConfig { crop: 40, input_stride: 2, ..ModelConfig::default() };
        let p = prepare(&maps, SampleRef { episode: 0, snapshot: 0 }, &model, &data, &[false; 3], None, &mut ChaCha8Rng::seed_from_u64(1));
        assert_eq!(p.goal, 1);
        let crop = 40;
        let at = |dr: f32, dc: f32| ((crop as f32 / 2.0 + dr / 2.0).floor() as usize, (crop as f32 / 2.0 + dc / 2.0).floor() as usize);
        let hits: Vec<(usize, usize)> = p.target.iter().enumerate().filter(|(_, v)| **v > 0.0).map(|(i, _)| (i / crop, i % crop)).collect();
        let (tr, tc) = at(17.0, 33.0);
        assert!(!hits.is_empty() && hits.iter().all(|&(r, c)| r.abs_diff(tr) <= 1 && c.abs_diff(tc) <= 1), "target {hits:?} vs ({tr}, {tc})");
        let plane = crop * crop;
        let mut weight = vec![0f32; plane];
        for &(px, k, v) in &p.entries {
            if k == 2 {
                weight[px as usize] += v;
            }
        }
        let (vr, vc) = at(-20.0, -30.0);
        let peak = weight.iter().enumerate().fold((0, 0f32), |b, (i, &v)| if v > b.1 { (i, v) } else { b }).0;
        assert!((peak / crop).abs_diff(vr) <= 1 && (peak % crop).abs_diff(vc) <= 1, "input peak {peak} vs ({vr}, {vc})");
    }

    /// `target_radius = 0.5` m: a one-cell hidden goal 2 cells right of the explored half's edge
    /// becomes a disk of radius 10 cells (0.5 m at 5 cm) cut at that edge: every unexplored cell
    /// within 10 cells is a positive, nothing explored or farther is.
    #[test]
    fn a_widened_target_is_the_unexplored_disk_around_the_goal() {
        let (m, input) = half_explored(2);
        let goal = 30 * m + m / 2 + 2;
        let mut last = input.clone();
        last.semantic.insert((goal as u32, 1), 255);
        let maps = one_input_episode(input, last);
        let still = AugmentConfig { flip: false, rotate: false, random_crop: false };
        let model = ModelConfig { crop: 64, ..ModelConfig::default() };
        let sample = SampleRef { episode: 0, snapshot: 0 };
        let data = DataConfig { target_radius: 0.5, augment: still, ..DataConfig::default() };
        let p = prepare(&maps, sample, &model, &data, &[false; 2], None, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(p.goal, 1);
        let (gr, gc) = ((goal / m) as isize, (goal % m) as isize);
        for (i, &v) in p.target.iter().enumerate() {
            let (r, c) = ((i / m) as isize, (i % m) as isize);
            let near = (r - gr).pow(2) + (c - gc).pow(2) <= 100;
            assert_eq!(v > 0.0, near && c >= (m / 2) as isize, "cell {r},{c}: {v}");
        }
        let plain = prepare(&maps, sample, &model, &DataConfig { augment: still, ..DataConfig::default() }, &[false; 2], None, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(plain.target.iter().filter(|&&v| v > 0.0).count(), 1, "off: the goal's own cell");
    }

    /// The region of cell `i` of an `m × m` map split in three: rows 0–19 are region 0, the
    /// rest left of column 48 region 1, and right of it `third`.
    fn three_rooms(m: usize, third: i16) -> impl Fn(usize) -> i16 {
        move |i| {
            if i / m < 20 {
                0
            } else if i % m < 48 {
                1
            } else {
                third
            }
        }
    }

    /// A region grid with one column per cell of `frame`, region `region(cell)`.
    fn grid_of(frame: crate::mapping::MapFrame, region: impl Fn(usize) -> i16) -> RegionGrid {
        let m = frame.size;
        let half = m as f32 / 2.0 * frame.cell;
        let grid = RegionGrid { origin: [frame.center_x - half, frame.center_z - half], size: frame.cell, dims: [m, m], region: (0..m * m).map(region).collect() };
        let lookup = grid.lookup(frame);
        assert_eq!((0..m * m).map(|c| lookup.at(c)).collect::<Vec<_>>(), grid.region, "one grid column per map cell");
        grid
    }

    /// `target_room = 0.5`: three rooms, rows 0–19 (region 0), rows 20–63 left of column 48
    /// (region 1, half explored) and right of it (region 2); the hidden goal lies in region 1.
    /// Every unexplored cell of region 1 gets 0.5, the goal's own cell keeps 1, nothing explored
    /// or in another room is a positive; without regions there is no room target.
    #[test]
    fn a_room_target_covers_the_unexplored_floor_of_the_goals_room() {
        let (m, input) = half_explored(2);
        let goal = 30 * m + m / 2 + 2;
        let mut last = input.clone();
        last.semantic.insert((goal as u32, 1), 255);
        let maps = one_input_episode(input, last);
        let region = three_rooms(m, 2);
        let grid = grid_of(maps.frame, &region);
        let still = AugmentConfig { flip: false, rotate: false, random_crop: false };
        let model = ModelConfig { crop: 64, ..ModelConfig::default() };
        let sample = SampleRef { episode: 0, snapshot: 0 };
        let data = DataConfig { target_room: 0.5, augment: still, ..DataConfig::default() };
        let p = prepare(&maps, sample, &model, &data, &[false; 2], Some(&CellRooms { regions: grid.lookup(maps.frame), labels: None }), &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(p.goal, 1);
        for (i, &v) in p.target.iter().enumerate() {
            let want = if i == goal {
                1.0
            } else if region(i) == 1 && i % m >= m / 2 {
                0.5
            } else {
                0.0
            };
            assert!((v - want).abs() < 1e-6, "cell {},{}: {v} (want {want})", i / m, i % m);
        }
        let none = prepare(&maps, sample, &model, &data, &[false; 2], None, &mut ChaCha8Rng::seed_from_u64(3));
        assert_eq!(none.target.iter().filter(|&&v| v > 0.0).count(), 1, "no regions: the goal's own cell");
    }

    /// `model.room_head`: every pixel of a prepared sample carries the room-type label of the
    /// region its source cell lies in (0 where the layout lists none), through any flip or
    /// rotation; without the head, or without labels, a sample has none.
    #[test]
    fn room_labels_follow_the_region_under_each_pixel() {
        let (m, input) = half_explored(2);
        let mut last = input.clone();
        last.semantic.insert(((30 * m + 40) as u32, 1), 255);
        let maps = one_input_episode(input, last);
        let grid = grid_of(maps.frame, three_rooms(m, -1));
        let regions = &grid.region;
        let labels: HashMap<i16, u8> = [(0, 3), (1, 8)].into();
        let rooms = CellRooms { regions: grid.lookup(maps.frame), labels: Some(&labels) };
        let data = DataConfig::default();
        let model = ModelConfig { crop: 48, room_head: true, ..ModelConfig::default() };
        let sample = SampleRef { episode: 0, snapshot: 0 };
        for seed in 0..20 {
            let p = prepare(&maps, sample, &model, &data, &[false; 2], Some(&rooms), &mut ChaCha8Rng::seed_from_u64(seed));
            // the same draw with the region ids as a plane, warped as targets are
            let warp = {
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let anchor = maps.agent_cell(0).map_or((m as f32 / 2.0, m as f32 / 2.0), |c| ((c / m) as f32, (c % m) as f32));
                Warp::sample_strided(&mut rng, m, 48, 1, anchor, &data.augment)
            };
            let plane: Vec<f32> = regions.iter().map(|&r| (r + 1) as f32).collect();
            let want: Vec<u8> = warp_nearest(&plane, m, &warp).iter().map(|&r| labels.get(&(r as i16 - 1)).copied().unwrap_or(0)).collect();
            assert_eq!(p.rooms, want, "seed {seed}");
            assert!(p.rooms.contains(&3) && p.rooms.contains(&8), "seed {seed}: both rooms are in the crop");
        }
        let off = ModelConfig { room_head: false, ..model.clone() };
        assert!(prepare(&maps, sample, &off, &data, &[false; 2], Some(&rooms), &mut ChaCha8Rng::seed_from_u64(1)).rooms.is_empty());
        let unlabelled = CellRooms { regions: grid.lookup(maps.frame), labels: None };
        assert!(prepare(&maps, sample, &model, &data, &[false; 2], Some(&unlabelled), &mut ChaCha8Rng::seed_from_u64(1)).rooms.is_empty());
    }
}
