//! Goal-agnostic frontier exploration planned on the agent's *own* map (never the ground truth):
//! frontiers are known-free cells next to unknown ones on a 20 cm planning grid; the agent picks a
//! reachable frontier at random with weight `exp(-d / temperature)` (so episodes in one scene
//! differ), follows the geodesic distance field towards it (unknown space counts as free, as in
//! SemExp's planner), and replans every few steps, on arrival and after collisions.

use std::collections::HashSet;

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::{Action, Pose, geodesic_distance};
use crate::mapping::CategoricalMap;

/// Explorer settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExploreConfig {
    /// Map cells per planning cell (4 × 5 cm = 20 cm).
    pub coarse: usize,
    /// Replan at least every this many steps.
    pub replan_every: usize,
    /// Frontier choice temperature (m): larger = farther frontiers are picked more often.
    pub temperature: f32,
    /// Obstacle confidence (0–255) from which a map cell blocks planning.
    pub obstacle_value: u8,
}

impl Default for ExploreConfig {
    fn default() -> Self {
        ExploreConfig { coarse: 4, replan_every: 10, temperature: 3.0, obstacle_value: 128 }
    }
}

/// The exploring agent's state.
pub struct Explorer {
    cfg: ExploreConfig,
    rng: ChaCha8Rng,
    goal: Option<usize>,
    /// Distance field to the goal over the planning window (window-local indices).
    field: Vec<f32>,
    /// Planning window in coarse cells: (row0, col0, rows, cols).
    window: (usize, usize, usize, usize),
    since_plan: usize,
    /// Coarse cells where a forward move was blocked (full map, coarse indices).
    collisions: HashSet<usize>,
    consecutive_collisions: usize,
    /// Bounds of the trajectory in map cells (row0, row1, col0, col1).
    visited: Option<(usize, usize, usize, usize)>,
}

impl Explorer {
    pub fn new(cfg: ExploreConfig, rng: ChaCha8Rng) -> Self {
        Explorer {
            cfg,
            rng,
            goal: None,
            field: Vec::new(),
            window: (0, 0, 0, 0),
            since_plan: usize::MAX,
            collisions: HashSet::new(),
            consecutive_collisions: 0,
            visited: None,
        }
    }

    /// The next action given the agent's map and pose; `collided` = the last forward was blocked.
    pub fn act(&mut self, map: &CategoricalMap, pose: Pose, collided: bool) -> Action {
        let frame = map.frame;
        let k = self.cfg.coarse.max(1);
        let cs = frame.size / k;
        let Some(agent_fine) = frame.cell_of(pose.x, pose.z) else { return Action::TurnLeft };
        let (ar, ac) = (agent_fine as usize / frame.size, agent_fine as usize % frame.size);
        self.visited = Some(match self.visited {
            None => (ar, ar, ac, ac),
            Some((r0, r1, c0, c1)) => (r0.min(ar), r1.max(ar), c0.min(ac), c1.max(ac)),
        });
        if collided {
            self.consecutive_collisions += 1;
            let (dx, dz) = pose.forward();
            if let Some(c) = frame.cell_of(pose.x + dx * 0.2, pose.z + dz * 0.2) {
                let (r, col) = (c as usize / frame.size / k, (c as usize % frame.size) / k);
                if (r, col) != (ar / k, ac / k) {
                    self.collisions.insert(r * cs + col);
                }
            }
            if self.consecutive_collisions >= 3 {
                self.goal = None;
                self.consecutive_collisions = 0;
                return if self.rng.random_bool(0.5) { Action::TurnLeft } else { Action::TurnRight };
            }
        } else {
            self.consecutive_collisions = 0;
        }
        let agent = (ar / k) * cs + ac / k;
        let reached = self.goal.map(|g| coarse_dist(g, agent, cs) <= 2).unwrap_or(true);
        if collided || reached || self.since_plan >= self.cfg.replan_every || !self.field_at(agent, cs).is_finite() {
            self.plan(map, agent, cs, k);
        }
        self.since_plan += 1;
        if self.goal.is_none() {
            return Action::TurnLeft;
        }
        // Follow the field downhill for a few cells and aim at that point.
        let (wr, wc, wh, ww) = self.window;
        let mut cur = agent;
        for _ in 0..3 {
            let (x, z) = ((cur % cs) as isize, (cur / cs) as isize);
            let mut best = (self.field_at(cur, cs), cur);
            for (dx, dz) in [(-1isize, 0isize), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)] {
                let (nx, nz) = (x + dx, z + dz);
                if nx < wc as isize || nz < wr as isize || nx as usize >= wc + ww || nz as usize >= wr + wh {
                    continue;
                }
                let n = nz as usize * cs + nx as usize;
                let d = self.field_at(n, cs);
                if d < best.0 {
                    best = (d, n);
                }
            }
            if best.1 == cur {
                break;
            }
            cur = best.1;
        }
        if cur == agent {
            self.goal = None;
            return Action::TurnLeft;
        }
        let fine_cell = ((cur / cs) * k + k / 2) * frame.size + (cur % cs) * k + k / 2;
        let (tx, tz) = frame.center(fine_cell as u32);
        super::aim(pose, tx, tz)
    }

    /// Field value at a full-map coarse cell (∞ outside the window).
    fn field_at(&self, c: usize, cs: usize) -> f32 {
        let (wr, wc, wh, ww) = self.window;
        let (r, col) = (c / cs, c % cs);
        if r < wr || col < wc || r >= wr + wh || col >= wc + ww {
            return f32::INFINITY;
        }
        self.field.get((r - wr) * ww + (col - wc)).copied().unwrap_or(f32::INFINITY)
    }

    fn plan(&mut self, map: &CategoricalMap, agent: usize, cs: usize, k: usize) {
        self.since_plan = 0;
        let m = map.frame.size;
        // Window: the trajectory's bounds plus the sensor range (everything seen lies inside).
        let reach = ((5.5 / map.frame.cell) as usize).div_ceil(k) + 2;
        let (r0, r1, c0, c1) = self.visited.unwrap_or((0, m - 1, 0, m - 1));
        let (wr, wc) = ((r0 / k).saturating_sub(reach), (c0 / k).saturating_sub(reach));
        let (wr1, wc1) = ((r1 / k + reach).min(cs - 1), (c1 / k + reach).min(cs - 1));
        let (wh, ww) = (wr1 - wr + 1, wc1 - wc + 1);
        self.window = (wr, wc, wh, ww);
        let mut blocked = vec![false; wh * ww];
        let mut explored = vec![0u16; wh * ww];
        for r in wr * k..(wr1 + 1) * k {
            let row = &map.obstacle[r * m..(r + 1) * m];
            let erow = &map.explored[r * m..(r + 1) * m];
            let lr = r / k - wr;
            for c in wc * k..(wc1 + 1) * k {
                let li = lr * ww + c / k - wc;
                if row[c] >= self.cfg.obstacle_value {
                    blocked[li] = true;
                }
                if erow[c] > 0 {
                    explored[li] += 1;
                }
            }
        }
        // Dilate map obstacles by one planning cell (≥ the agent radius); collisions undilated.
        let mut passable = vec![true; wh * ww];
        for z in 0..wh {
            for x in 0..ww {
                if !blocked[z * ww + x] {
                    continue;
                }
                for dz in -1isize..=1 {
                    for dx in -1isize..=1 {
                        let (nx, nz) = (x as isize + dx, z as isize + dz);
                        if nx >= 0 && nz >= 0 && (nx as usize) < ww && (nz as usize) < wh {
                            passable[nz as usize * ww + nx as usize] = false;
                        }
                    }
                }
            }
        }
        for &c in &self.collisions {
            let (r, col) = (c / cs, c % cs);
            if r >= wr && col >= wc && r <= wr1 && col <= wc1 {
                passable[(r - wr) * ww + col - wc] = false;
            }
        }
        // The agent's own cell and its unblocked neighbours are free (it is standing there).
        let la = (agent / cs - wr) * ww + agent % cs - wc;
        passable[la] = true;
        let (az, ax) = ((la / ww) as isize, (la % ww) as isize);
        for dz in -1isize..=1 {
            for dx in -1isize..=1 {
                let (nx, nz) = (ax + dx, az + dz);
                if nx >= 0 && nz >= 0 && (nx as usize) < ww && (nz as usize) < wh {
                    let n = nz as usize * ww + nx as usize;
                    if !blocked[n] && !self.collisions.contains(&((wr + nz as usize) * cs + wc + nx as usize)) {
                        passable[n] = true;
                    }
                }
            }
        }
        let from_agent = geodesic_distance(&passable, ww, wh, &[la]);
        let full = (k * k) as u16;
        let known = |c: usize| explored[c] * 2 >= full;
        let unknown = |c: usize| explored[c] * 10 < full;
        let mut candidates: Vec<(usize, f32)> = Vec::new();
        let cell_m = map.frame.cell * k as f32;
        for z in 1..wh.saturating_sub(1) {
            for x in 1..ww.saturating_sub(1) {
                let c = z * ww + x;
                if !passable[c] || !known(c) || !from_agent[c].is_finite() {
                    continue;
                }
                if unknown(c - 1) || unknown(c + 1) || unknown(c - ww) || unknown(c + ww) {
                    let d = from_agent[c] * cell_m;
                    if d > 0.6 {
                        candidates.push((c, (-d / self.cfg.temperature).exp()));
                    }
                }
            }
        }
        if candidates.is_empty() {
            // Nothing left to explore nearby: wander to a random reachable cell.
            candidates = (0..wh * ww).filter(|&c| from_agent[c].is_finite() && from_agent[c] * cell_m > 1.0).map(|c| (c, 1.0)).collect();
        }
        if candidates.is_empty() {
            self.goal = None;
            self.field = vec![f32::INFINITY; wh * ww];
            return;
        }
        let total: f32 = candidates.iter().map(|c| c.1).sum();
        let mut x = self.rng.random_range(0.0..total.max(f32::MIN_POSITIVE));
        let goal = candidates
            .iter()
            .find(|c| {
                x -= c.1;
                x <= 0.0
            })
            .unwrap_or(candidates.last().expect("non-empty"))
            .0;
        self.goal = Some((wr + goal / ww) * cs + wc + goal % ww);
        self.field = geodesic_distance(&passable, ww, wh, &[goal]);
    }
}

fn coarse_dist(a: usize, b: usize, cs: usize) -> usize {
    let (ax, az, bx, bz) = (a % cs, a / cs, b % cs, b / cs);
    ax.abs_diff(bx).max(az.abs_diff(bz))
}
