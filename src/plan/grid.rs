//! The planning grid: the agent's categorical map at 20 cm ([`CELLS`] × [`CELLS`] map cells a
//! planning cell), where a cell is passable when no map obstacle lies within the agent's
//! clearance of its centre, unknown space counts as free and collision marks block.

use std::collections::HashMap;

use crate::mapping::CategoricalMap;

/// Map cells per planning cell along each axis (4 × 5 cm = 20 cm).
pub const CELLS: usize = 4;
/// Map obstacle confidence (0–255) from which a map cell blocks planning.
pub const OBSTACLE: u8 = 128;
/// Clearance of a planning cell's centre: it is passable when no map obstacle cell lies within
/// this many map cells of it along both axes, i.e. every obstacle cell's centre is at least
/// `(CLEARANCE + 1) × 5 cm` = 0.2 m away along one axis (its edge 0.175 m: the 0.18 m agent
/// radius; PEANUT dilates by a disk of 4 cells at 5 cm). Measured at map resolution, so a
/// 0.7 m doorway keeps passable planning cells (the old 20 cm dilation closed it).
pub const CLEARANCE: usize = 3;
/// The clearance the explorer falls back to when nothing unexplored is reachable with
/// [`CLEARANCE`] (the map's obstacles are a little wider than the objects): 0.125 m.
pub const TIGHT_CLEARANCE: usize = 2;
/// Planning cells beyond the explored part of the map kept passable (unknown space to plan into).
pub const MARGIN: usize = 3;

/// The agent's map on the planning grid.
pub struct PlanGrid {
    /// Planning cells per side.
    pub side: usize,
    /// The agent can stand at the cell's centre as far as the map knows (unknown counts as free).
    pub passable: Vec<bool>,
    /// At least half of the cell's map cells are explored, or the cell is excluded from goal
    /// choice ([`Self::exclude_near`]).
    pub explored: Vec<bool>,
    /// At least half of the cell's map cells are explored, or the agent has been there
    /// ([`Self::add_visited`]): `explored` without the exclusions.
    pub seen: Vec<bool>,
    /// Planning cell size (m).
    pub cell: f32,
    /// Holds a map obstacle or a collision mark itself (not just within the clearance).
    blocked: Vec<bool>,
}

impl PlanGrid {
    /// Builds the grid; `collisions` are planning cells where a forward move was blocked.
    ///
    /// Only the window around the explored part of the map (plus [`MARGIN`] planning cells) is
    /// passable: everything beyond it is unknown, so plans and goals never need it, and
    /// building and searching the grid costs the size of the explored area, not of the map.
    pub fn new<'a>(map: &CategoricalMap, collisions: impl IntoIterator<Item = &'a usize>) -> Self {
        let m = map.frame.size;
        Self::with_known(map, collisions, CLEARANCE, explored_box(map, 0..m, 0..m))
    }

    /// [`Self::new`] with another clearance (map cells, see [`CLEARANCE`]) and given the bounding
    /// box of the map's explored cells (map cells, inclusive; see `explored_box`), which a
    /// caller that follows one agent keeps up to date cheaply instead of scanning the whole map.
    pub fn with_known<'a>(map: &CategoricalMap, collisions: impl IntoIterator<Item = &'a usize>, clearance: usize, known: Option<[usize; 4]>) -> Self {
        let m = map.frame.size;
        let side = m / CELLS;
        let mut blocked = vec![false; side * side];
        let mut explored = vec![0u16; side * side];
        let mut passable = vec![false; side * side];
        let [z0, z1, x0, x1] = known_window(known, side);
        if z1 > z0 && x1 > x0 {
            // Obstacles over the window and the clearance around it.
            let rows = ((z0 * CELLS).saturating_sub(clearance), (z1 * CELLS + clearance).min(m));
            let cols = ((x0 * CELLS).saturating_sub(clearance), (x1 * CELLS + clearance).min(m));
            let counts = ObstacleCounts::new(map, rows, cols);
            for r in z0 * CELLS..z1 * CELLS {
                let (row, erow) = (&map.obstacle[r * m..(r + 1) * m], &map.explored[r * m..(r + 1) * m]);
                for c in x0 * CELLS..x1 * CELLS {
                    let li = (r / CELLS) * side + c / CELLS;
                    blocked[li] |= row[c] >= OBSTACLE;
                    explored[li] += (erow[c] > 0) as u16;
                }
            }
            for z in z0..z1 {
                for x in x0..x1 {
                    passable[z * side + x] = counts.near(z * CELLS + CELLS / 2, x * CELLS + CELLS / 2, clearance) == 0;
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
        let half = (CELLS * CELLS / 2) as u16;
        let explored: Vec<bool> = explored.iter().map(|&e| e >= half).collect();
        PlanGrid { side, passable, seen: explored.clone(), explored, cell: map.frame.cell * CELLS as f32, blocked }
    }

    /// Planning cell of a map cell.
    pub fn of(&self, map_cell: usize, map_size: usize) -> usize {
        planning_cell(map_cell, map_size)
    }

    /// The map cell at the centre of planning cell `c`.
    pub fn center(&self, c: usize, map_size: usize) -> usize {
        ((c / self.side) * CELLS + CELLS / 2) * map_size + (c % self.side) * CELLS + CELLS / 2
    }

    /// Marks the planning cells within `radius` (m) of planning cell `agent` as explored, so
    /// that goal selection never proposes a goal that counts as reached where the agent stands.
    pub fn exclude_near(&mut self, agent: usize, radius: f32) {
        let side = self.side;
        disc(side, agent, radius / self.cell, |c| self.explored[c] = true);
    }

    /// Marks `visited` planning cells as explored (see [`Visited`]).
    pub fn add_visited(&mut self, visited: &Visited) {
        for ((e, s), &v) in self.explored.iter_mut().zip(self.seen.iter_mut()).zip(&visited.cells) {
            *e |= v;
            *s |= v;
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
        segment_clear(map, from, to, |cell| {
            let c = self.of(cell, map.frame.size);
            self.passable[c] || c == agent || allowed.contains(&c)
        })
    }

    /// Frees the agent's own cell and its neighbours that hold no obstacle themselves (it
    /// stands there, so the clearance is too cautious) so it can always plan out of it.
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

/// The planning cell of map cell `map_cell` on a map of side `map_size`.
pub fn planning_cell(map_cell: usize, map_size: usize) -> usize {
    let side = map_size / CELLS;
    ((map_cell / map_size) / CELLS).min(side - 1) * side + ((map_cell % map_size) / CELLS).min(side - 1)
}

/// Whether every map cell the straight segment `from → to` (world m) crosses, sampled every
/// half cell after `from`, lies on the map and satisfies `clear`.
pub(crate) fn segment_clear(map: &CategoricalMap, from: (f32, f32), to: (f32, f32), clear: impl Fn(usize) -> bool) -> bool {
    let len = ((to.0 - from.0).powi(2) + (to.1 - from.1).powi(2)).sqrt();
    let n = (len / (map.frame.cell * 0.5)).ceil() as usize;
    (1..=n).all(|s| {
        let t = s as f32 / n as f32;
        map.frame.cell_of(from.0 + (to.0 - from.0) * t, from.1 + (to.1 - from.1) * t).is_some_and(|c| clear(c as usize))
    })
}

/// Map obstacle cells counted over a window of the map (an integral image), for clearance
/// tests: how many lie near any map cell.
pub(crate) struct ObstacleCounts {
    r0: usize,
    c0: usize,
    h: usize,
    w: usize,
    /// `sum[r * (w + 1) + c]`: obstacles in the window's rows `< r` and columns `< c`.
    sum: Vec<u32>,
}

impl ObstacleCounts {
    /// Over map rows `rows.0..rows.1` and columns `cols.0..cols.1`.
    pub fn new(map: &CategoricalMap, rows: (usize, usize), cols: (usize, usize)) -> Self {
        let m = map.frame.size;
        let (h, w) = (rows.1 - rows.0, cols.1 - cols.0);
        let mut sum = vec![0u32; (h + 1) * (w + 1)];
        for r in 0..h {
            let row = &map.obstacle[(rows.0 + r) * m + cols.0..(rows.0 + r) * m + cols.1];
            let mut acc = 0u32;
            for (c, &v) in row.iter().enumerate() {
                acc += (v >= OBSTACLE) as u32;
                sum[(r + 1) * (w + 1) + c + 1] = sum[r * (w + 1) + c + 1] + acc;
            }
        }
        ObstacleCounts { r0: rows.0, c0: cols.0, h, w, sum }
    }

    /// Obstacle cells within `k` map cells (along both axes) of map cell (`row`, `col`), counting
    /// the part of that box inside the window.
    pub fn near(&self, row: usize, col: usize, k: usize) -> u32 {
        let clip = |v: isize, lo: usize, n: usize| (v - lo as isize).clamp(0, n as isize) as usize;
        let (k, row, col) = (k as isize, row as isize, col as isize);
        let (a, b) = (clip(row - k, self.r0, self.h), clip(row + k + 1, self.r0, self.h));
        let (c, d) = (clip(col - k, self.c0, self.w), clip(col + k + 1, self.c0, self.w));
        let at = |r: usize, c: usize| self.sum[r * (self.w + 1) + c];
        at(b, d) + at(a, c) - at(a, d) - at(b, c)
    }
}

/// The bounding box `[r0, r1, c0, c1]` (map cells, inclusive) of the explored cells of `map` in
/// rows `rows` and columns `cols`, if any.
pub fn explored_box(map: &CategoricalMap, rows: std::ops::Range<usize>, cols: std::ops::Range<usize>) -> Option<[usize; 4]> {
    let m = map.frame.size;
    let (mut r0, mut r1, mut c0, mut c1) = (usize::MAX, 0, usize::MAX, 0);
    for r in rows.start..rows.end.min(m) {
        let row = &map.explored[r * m + cols.start.min(m)..r * m + cols.end.min(m)];
        if let Some(first) = row.iter().position(|&v| v > 0) {
            let last = row.iter().rposition(|&v| v > 0).unwrap_or(first);
            (r0, r1, c0, c1) = (r0.min(r), r1.max(r), c0.min(cols.start + first), c1.max(cols.start + last));
        }
    }
    (r0 != usize::MAX).then_some([r0, r1, c0, c1])
}

/// `[z0, z1, x0, x1)` (planning cells): the explored box `known` (map cells, see
/// [`explored_box`]) grown by [`MARGIN`], or an empty window.
fn known_window(known: Option<[usize; 4]>, side: usize) -> [usize; 4] {
    let Some([r0, r1, c0, c1]) = known else { return [0; 4] };
    let lo = |v: usize| (v / CELLS).saturating_sub(MARGIN);
    let hi = |v: usize| (v / CELLS + 1 + MARGIN).min(side);
    [lo(r0), hi(r1), lo(c0), hi(c1)]
}

/// Calls `f` on every cell of a `side × side` grid within `radius` cells of cell `center`.
pub(crate) fn disc(side: usize, center: usize, radius: f32, mut f: impl FnMut(usize)) {
    // no cell lies farther than the grid's side (a huge radius must not loop for ever)
    let r = radius.floor().min(side as f32) as isize;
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

/// Collision marks: planning cells where a forward move was blocked, each with the step it was
/// last hit. Marks older than the memory are forgotten, so a wrong mark (the agent was turned
/// away from a passage, or an obstacle's edge) cannot wall the agent in for the whole episode.
#[derive(Debug, Default, Clone)]
pub struct Collisions {
    marks: HashMap<usize, usize>,
}

impl Collisions {
    pub fn mark(&mut self, cell: usize, step: usize) {
        self.marks.insert(cell, step);
    }

    /// Drops marks last hit before `step - memory`.
    pub fn forget_older(&mut self, step: usize, memory: usize) {
        self.marks.retain(|_, &mut s| s + memory > step);
    }

    pub fn clear(&mut self) {
        self.marks.clear();
    }

    pub fn cells(&self) -> impl Iterator<Item = &usize> {
        self.marks.keys()
    }

    pub fn len(&self) -> usize {
        self.marks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.marks.is_empty()
    }
}

/// The 8 neighbours (and the cell itself when `with_self`) inside a `side × side` grid.
pub(crate) fn neighbours(x: usize, z: usize, side: usize, with_self: bool) -> impl Iterator<Item = (usize, usize)> {
    (-1isize..=1).flat_map(move |dz| (-1isize..=1).map(move |dx| (dx, dz))).filter_map(move |(dx, dz)| {
        let (nx, nz) = (x as isize + dx, z as isize + dz);
        let inside = nx >= 0 && nz >= 0 && (nx as usize) < side && (nz as usize) < side;
        (inside && (with_self || (dx, dz) != (0, 0))).then_some((nx as usize, nz as usize))
    })
}
