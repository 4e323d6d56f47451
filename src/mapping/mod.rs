//! Categorical semantic maps (paper Sec. 3.2.1, the SemExp/PEANUT procedure): an
//! `(N + 2) × M × M` map at 5 cm per cell, centred on the episode start and aligned with the world
//! axes (row = +z, column = +x). Channel 0 is obstacle, 1 explored, `2 + i` category `i` of the
//! vocabulary. Values are confidences in `[0, 1]` stored as `u8` (×255); each frame's
//! `clamp(hits / threshold)` is merged into the map by `max`, so maps only grow over time.
//!
//! Maps are sparse: obstacle and explored are dense planes, categories a `(cell, category) →
//! value` table (most cells hold none). [`CategoricalMap::to_dense`] gives the dense array.

use std::collections::HashMap;

use crate::scene::{EMPTY, Scene};
use crate::sim::sensor::Hit;
use crate::vocab::Label;

/// Map settings. Defaults are PEANUT's (960 × 960, 5 cm) with SemExp's thresholds.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MapConfig {
    /// Map side M in cells (PEANUT `map_size_cm 4800` / 5 = 960).
    pub size: usize,
    /// Cell edge (m), 0.05 (`map_resolution 5`).
    pub cell: f32,
    /// Obstacle band above the floor: `[obstacle_min, camera height + 0.01)` (m).
    pub obstacle_min: f32,
    /// Hits per cell and frame for obstacle confidence 1 (SemExp `map_pred_threshold`).
    pub obstacle_threshold: f32,
    /// Hits per cell and frame for explored confidence 1.
    pub explored_threshold: f32,
    /// Hits per cell and frame for category confidence 1 (SemExp `cat_pred_threshold`).
    pub category_threshold: f32,
    /// Category hits count from this height above the floor (m), excluding the floor itself.
    pub category_min: f32,
    /// Radius around the agent marked explored (m).
    pub footprint_radius: f32,
}

/// How far above the floor the ground truth of a top storey (open above) reaches (m).
const GROUND_TRUTH_OPEN_TOP: f32 = 3.0;

impl Default for MapConfig {
    fn default() -> Self {
        MapConfig {
            size: 960,
            cell: 0.05,
            obstacle_min: 0.25,
            obstacle_threshold: 1.0,
            explored_threshold: 1.0,
            category_threshold: 5.0,
            category_min: 0.05,
            footprint_radius: 0.2,
        }
    }
}

pub use crate::scene::MapFrame;
use crate::scene::Band;

/// Where an agent observes from: the height of its feet (SemExp/PEANUT measure the obstacle
/// and category bands from the agent, so they climb with it on stairs) and the height band of
/// its storey (hits outside it are another storey's: nothing of them reaches the map).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Level {
    pub feet: f32,
    pub band: Band,
}

impl Level {
    /// A single-level scene: feet at `floor`, every height mapped.
    pub fn flat(floor: f32) -> Self {
        Level { feet: floor, band: Band::ALL }
    }
}

/// A sparse categorical map.
#[derive(Debug, Clone, PartialEq)]
pub struct CategoricalMap {
    pub frame: MapFrame,
    /// Number of categories N.
    pub categories: usize,
    pub obstacle: Vec<u8>,
    pub explored: Vec<u8>,
    /// `(cell, category) → value`.
    pub semantic: HashMap<(u32, u16), u8>,
}

/// Reusable per-frame counters (dense, reset through a touched list).
#[derive(Debug, Clone, Default)]
pub struct FrameCounts {
    obstacle: Vec<u16>,
    explored: Vec<u16>,
    /// First category seen in a cell this frame and its count; further categories spill over.
    first: Vec<(u16, u16)>,
    spill: HashMap<(u32, u16), u32>,
    touched: Vec<u32>,
}

const NO_CATEGORY: u16 = u16::MAX;

#[inline]
fn conf(count: u32, threshold: f32) -> u8 {
    ((count as f32 / threshold).min(1.0) * 255.0).round() as u8
}

impl CategoricalMap {
    /// An empty map.
    pub fn new(frame: MapFrame, categories: usize) -> Self {
        let n = frame.size * frame.size;
        CategoricalMap { frame, categories, obstacle: vec![0; n], explored: vec![0; n], semantic: HashMap::new() }
    }

    /// Integrates one frame of depth hits. `labels[id]` is the label of instance `id`;
    /// `level` where the agent stands (hits outside its storey band are dropped, the obstacle
    /// and category bands are measured from its feet); `agent` its position (footprint marked
    /// explored).
    pub fn integrate(&mut self, cfg: &MapConfig, cam_height: f32, hits: &[Hit], labels: &[Label], level: Level, agent: (f32, f32), scratch: &mut FrameCounts) {
        let floor = level.feet;
        let n = self.obstacle.len();
        if scratch.explored.len() != n {
            scratch.obstacle = vec![0; n];
            scratch.explored = vec![0; n];
            scratch.first = vec![(NO_CATEGORY, 0); n];
        }
        scratch.spill.clear();
        scratch.touched.clear();
        let obs_lo = floor + cfg.obstacle_min;
        let obs_hi = floor + cam_height + 0.01;
        let cat_lo = floor + cfg.category_min;
        for h in hits {
            if !level.band.contains(h.y) {
                continue;
            }
            let Some(cell) = self.frame.cell_of(h.x, h.z) else { continue };
            let c = cell as usize;
            if scratch.explored[c] == 0 {
                scratch.touched.push(cell);
            }
            scratch.explored[c] = scratch.explored[c].saturating_add(1);
            if h.y >= obs_lo && h.y < obs_hi {
                scratch.obstacle[c] = scratch.obstacle[c].saturating_add(1);
            }
            if h.y >= cat_lo {
                if let Some(Label::Category(k)) = labels.get(h.id as usize) {
                    let f = &mut scratch.first[c];
                    if f.0 == NO_CATEGORY || f.0 == *k {
                        *f = (*k, f.1.saturating_add(1));
                    } else {
                        *scratch.spill.entry((cell, *k)).or_default() += 1;
                    }
                }
            }
        }
        for &cell in &scratch.touched {
            let c = cell as usize;
            let v = conf(scratch.explored[c] as u32, cfg.explored_threshold);
            self.explored[c] = self.explored[c].max(v);
            if scratch.obstacle[c] > 0 {
                let v = conf(scratch.obstacle[c] as u32, cfg.obstacle_threshold);
                self.obstacle[c] = self.obstacle[c].max(v);
            }
            let (k, cnt) = scratch.first[c];
            if k != NO_CATEGORY {
                let v = conf(cnt as u32, cfg.category_threshold);
                let e = self.semantic.entry((cell, k)).or_insert(0);
                *e = (*e).max(v);
            }
            scratch.explored[c] = 0;
            scratch.obstacle[c] = 0;
            scratch.first[c] = (NO_CATEGORY, 0);
        }
        for (&key, &cnt) in &scratch.spill {
            let v = conf(cnt, cfg.category_threshold);
            let e = self.semantic.entry(key).or_insert(0);
            *e = (*e).max(v);
        }
        // agent footprint
        let r = cfg.footprint_radius;
        let steps = (r / self.frame.cell).ceil() as i32;
        for dz in -steps..=steps {
            for dx in -steps..=steps {
                let (ox, oz) = (dx as f32 * self.frame.cell, dz as f32 * self.frame.cell);
                if ox * ox + oz * oz <= r * r {
                    if let Some(c) = self.frame.cell_of(agent.0 + ox, agent.1 + oz) {
                        self.explored[c as usize] = 255;
                    }
                }
            }
        }
    }

    /// Cells with any exploration (value > 0).
    pub fn explored_cells(&self) -> usize {
        self.explored.iter().filter(|&&v| v > 0).count()
    }

    /// Semantic entries sorted by (cell, category).
    pub fn semantic_sorted(&self) -> Vec<(u32, u16, u8)> {
        let mut v: Vec<(u32, u16, u8)> = self.semantic.iter().map(|(&(c, k), &x)| (c, k, x)).collect();
        v.sort_unstable();
        v
    }

    /// Dense `(N + 2) × M × M` array, channel-major.
    pub fn to_dense(&self) -> Vec<u8> {
        let n = self.frame.size * self.frame.size;
        let mut out = vec![0u8; (self.categories + 2) * n];
        out[..n].copy_from_slice(&self.obstacle);
        out[n..2 * n].copy_from_slice(&self.explored);
        for (&(c, k), &v) in &self.semantic {
            out[(2 + k as usize) * n + c as usize] = v;
        }
        out
    }

    /// The full-storey ground-truth map in `frame` for the storey with floor `floor` and height
    /// band `band`: every voxel of a category object from `category_min` above the floor up
    /// to the band top (3 m above the floor for the top storey) marks its cell (255); obstacle
    /// = structure or objects in the obstacle band; explored = cells the floor covers.
    pub fn ground_truth(scene: &Scene, frame: MapFrame, categories: usize, cfg: &MapConfig, cam_height: f32, floor: f32, band: Band) -> Self {
        let mut m = CategoricalMap::new(frame, categories);
        let labels = scene.label_table();
        let g = &scene.grid;
        let yi = |h: f32| (((h - g.origin[1]) / g.size).floor().max(0.0) as usize).min(g.dims[1]);
        // The band's top voxel row is the last one inside it (the underside of the storey above).
        let top = yi(band.top_or(floor + GROUND_TRUTH_OPEN_TOP)).min(g.dims[1]);
        let obs_lo = yi(floor + cfg.obstacle_min);
        let obs_hi = yi(floor + cam_height + 0.01).min(top).max(obs_lo);
        let (floor_lo, floor_hi) = (yi((floor - 0.15).max(band.bottom)), yi(floor + 0.1) + 1);
        let cat_lo = yi(floor + cfg.category_min);
        let top = top.max(cat_lo);
        for z in 0..g.dims[2] {
            for x in 0..g.dims[0] {
                let (wx, wz) = (g.origin[0] + (x as f32 + 0.5) * g.size, g.origin[2] + (z as f32 + 0.5) * g.size);
                let Some(cell) = frame.cell_of(wx, wz) else { continue };
                let col = g.column(x, z);
                if col[floor_lo..floor_hi.min(col.len())].iter().any(|&v| v != EMPTY) {
                    m.explored[cell as usize] = 255;
                }
                if col[obs_lo..obs_hi].iter().any(|&v| v != EMPTY) {
                    m.obstacle[cell as usize] = 255;
                }
                for &v in &col[cat_lo..top] {
                    if v == EMPTY {
                        continue;
                    }
                    if let Some(Label::Category(c)) = labels.get(v as usize) {
                        m.semantic.insert((cell, *c), 255);
                    }
                }
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::VoxelGrid;
    use crate::sim::Pose;
    use crate::sim::sensor::{CameraConfig, SpanScene, render};

    /// Floor (id 1), a closed wall at z = -2 (id 2), a 0.4 m box (id 3) centred at (1, -1).
    fn room() -> VoxelGrid {
        let mut g = VoxelGrid::new([-3.0, -0.05, -4.0], 0.05, [120, 60, 120]);
        for z in 0..120 {
            for x in 0..120 {
                let i = g.index(x, 0, z);
                g.ids[i] = 1;
                if (39..41).contains(&z) {
                    for y in 1..50 {
                        let i = g.index(x, y, z);
                        g.ids[i] = 2;
                    }
                }
                let (wx, wz) = (-3.0 + (x as f32 + 0.5) * 0.05, -4.0 + (z as f32 + 0.5) * 0.05);
                if (wx - 1.0).abs() < 0.2 && (wz + 1.0).abs() < 0.2 {
                    for y in 1..12 {
                        let i = g.index(x, y, z);
                        g.ids[i] = 3;
                    }
                }
            }
        }
        g
    }

    fn observe(map: &mut CategoricalMap, pose: Pose) {
        let g = room();
        let cam = CameraConfig::default();
        let mut hits = Vec::new();
        render(&SpanScene::new(&g), &cam, pose, 0.0, &mut hits);
        let labels = [Label::Other, Label::Structural, Label::Structural, Label::Category(5)];
        map.integrate(&MapConfig::default(), cam.camera_height, &hits, &labels, Level::flat(0.0), (pose.x, pose.z), &mut FrameCounts::default());
    }

    fn frame() -> MapFrame {
        MapFrame { center_x: 0.0, center_z: 0.0, size: 240, cell: 0.05 }
    }

    #[test]
    fn object_in_view_lands_in_its_channel_at_the_right_cell() {
        let mut m = CategoricalMap::new(frame(), 8);
        observe(&mut m, Pose { x: 0.0, z: 0.0, heading: 0.0 });
        let target = frame().cell_of(1.0, -1.0).unwrap() as i64;
        let found = m.semantic.iter().filter(|(k, v)| k.1 == 5 && **v > 0).map(|(k, _)| k.0 as i64).collect::<Vec<_>>();
        assert!(!found.is_empty(), "the box was not mapped");
        let _ = target;
        // every mapped category cell lies within the box footprint ±1 cell
        for c in &found {
            let (x, z) = frame().center(*c as u32);
            assert!((x - 1.0).abs() <= 0.2 + 0.05 && (z + 1.0).abs() <= 0.2 + 0.05, "category at ({x}, {z})");
        }
        assert!(found.len() >= 8, "only {} category cells for a 0.4 m box at 1.4 m", found.len());
    }

    #[test]
    fn nothing_behind_a_closed_wall_is_marked() {
        let mut m = CategoricalMap::new(frame(), 8);
        for k in 0..12 {
            observe(&mut m, Pose { x: -0.5, z: -0.5, heading: k as f32 * 0.5236 });
        }
        for c in 0..m.explored.len() as u32 {
            if m.explored[c as usize] > 0 || m.obstacle[c as usize] > 0 {
                let (_, z) = m.frame.center(c);
                assert!(z > -2.05 - 0.05, "cell at z = {z} behind the wall is marked");
            }
        }
        assert!(m.explored_cells() > 1000);
    }

    #[test]
    fn integration_only_grows_the_map() {
        let mut m = CategoricalMap::new(frame(), 8);
        let mut prev = m.clone();
        for k in 0..6 {
            observe(&mut m, Pose { x: 0.3 * k as f32 - 1.0, z: 0.0, heading: k as f32 * 0.9 });
            for i in 0..m.explored.len() {
                assert!(m.explored[i] >= prev.explored[i] && m.obstacle[i] >= prev.obstacle[i]);
            }
            for (k, v) in &prev.semantic {
                assert!(m.semantic[k] >= *v);
            }
            prev = m.clone();
        }
    }
}
