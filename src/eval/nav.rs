//! Closed-loop ObjectNav in our simulator: episodes (seeded start and goal, exact geodesic
//! shortest path to the nearest success cell), the agent loop (map with the factory's sensor and
//! mapping; a long-term goal every 10 steps or on arrival; once the goal category is in the
//! agent's map, walk to it and stop), and the metrics Success, SPL and distance to goal.
//!
//! Success (Habitat ObjectNav): stop within 1 m of an instance of the goal category with a line
//! of sight to it. Success cells are precomputed per goal on the navigation grid from the
//! ground-truth map: navigable cells within 1 m of a goal cell whose straight line to it crosses
//! no obstacle other than the goal object itself.

use std::collections::{HashMap, HashSet};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::policy::{COARSE, Coarse, GoalPolicy, Navigator, Visited, long_term_goal};
use super::stats::{self, Interval};
use crate::mapping::{CategoricalMap, FrameCounts, MapConfig, MapFrame};
use crate::scene::Scene;
use crate::sim::sensor::{self, CameraConfig, SpanScene};
use crate::sim::{Action, AgentConfig, NavGrid, Pose, geodesic_distance};
use crate::vocab::Label;

/// Closed-loop settings (ObjectNav HM3D values; PEANUT's planner constants).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    pub max_steps: usize,
    /// Stop within this distance of the goal with line of sight = success (m).
    pub success_distance: f32,
    /// A new long-term goal every this many steps …
    pub goal_every: usize,
    /// … or when within this distance of the current one (m).
    pub goal_reached: f32,
    /// The agent calls stop when its map shows the goal category this close (m).
    pub stop_distance: f32,
    /// Episodes start at least this far (geodesic) from success (m).
    pub min_start_distance: f32,
    /// Cells this close to a past position count as explored for goal selection (m; see
    /// [`Visited`]).
    pub visited_radius: f32,
    pub agent: AgentConfig,
    pub camera: CameraConfig,
    pub map: MapConfig,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            max_steps: 500,
            success_distance: 1.0,
            goal_every: 10,
            goal_reached: 0.75,
            stop_distance: 0.8,
            min_start_distance: 1.5,
            visited_radius: 1.0,
            agent: AgentConfig::default(),
            camera: CameraConfig::default(),
            map: MapConfig::default(),
        }
    }
}

/// What an episode looks for: a training category (a channel of the agent's map) or a category
/// of the `unseen` split (never in training maps: `other` on the agent's map, so the model only
/// has its name's embedding and the room context to go on).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalClass {
    Category(u16),
    Unseen(u16),
}

impl GoalClass {
    /// The class of an instance label (`None` for structure and `other`).
    pub fn of(label: &Label) -> Option<GoalClass> {
        match *label {
            Label::Category(k) => Some(GoalClass::Category(k)),
            Label::Unseen(u) => Some(GoalClass::Unseen(u)),
            _ => None,
        }
    }
}

/// Map cells of every goal class in `frame`: columns of `scene` holding an instance of the class
/// between `category_min` above the floor and 3 m (the band the agent's map labels).
pub fn goal_cells(scene: &Scene, frame: MapFrame, cfg: &MapConfig, floor: f32) -> HashMap<GoalClass, Vec<u32>> {
    let labels = scene.label_table();
    let g = &scene.grid;
    let yi = |h: f32| (((h - g.origin[1]) / g.size).floor().max(0.0) as usize).min(g.dims[1]);
    let (lo, hi) = (yi(floor + cfg.category_min), yi(floor + 3.0));
    let mut sets: HashMap<GoalClass, HashSet<u32>> = HashMap::new();
    for z in 0..g.dims[2] {
        for x in 0..g.dims[0] {
            let (wx, wz) = (g.origin[0] + (x as f32 + 0.5) * g.size, g.origin[2] + (z as f32 + 0.5) * g.size);
            let Some(cell) = frame.cell_of(wx, wz) else { continue };
            for &v in &g.column(x, z)[lo..hi] {
                if let Some(k) = labels.get(v as usize).and_then(GoalClass::of) {
                    sets.entry(k).or_default().insert(cell);
                }
            }
        }
    }
    sets.into_iter()
        .map(|(k, s)| {
            let mut v: Vec<u32> = s.into_iter().collect();
            v.sort_unstable();
            (k, v)
        })
        .collect()
}

/// One ObjectNav episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavEpisode {
    pub scene: String,
    pub id: u32,
    pub start: Pose,
    pub goal: GoalClass,
    pub goal_name: String,
    /// `seen` (a training goal) or `unseen`.
    pub split: String,
    /// Geodesic shortest path to success (m).
    pub shortest: f32,
}

/// A scene prepared for navigation.
pub struct NavWorld<'a> {
    pub id: String,
    pub scene: &'a Scene,
    pub nav: NavGrid,
    pub spans: SpanScene,
    pub labels: Vec<Label>,
    pub categories: usize,
    /// Per goal class: geodesic distance (m) from every navigation cell to success.
    to_success: HashMap<GoalClass, Vec<f32>>,
    pub ground_truth: CategoricalMap,
    /// Ground-truth cells of every goal class (seen and unseen) in the ground truth's frame.
    pub goals: HashMap<GoalClass, Vec<u32>>,
}

impl<'a> NavWorld<'a> {
    /// The world on the scene's lowest floor.
    pub fn new(id: &str, scene: &'a Scene, categories: usize, cfg: &NavConfig) -> Self {
        Self::on_floor(id, scene, categories, cfg, None)
    }

    /// The world on the floor at height `floor` (world y; default the lowest).
    pub fn on_floor(id: &str, scene: &'a Scene, categories: usize, cfg: &NavConfig, floor: Option<f32>) -> Self {
        let nav = match floor {
            Some(f) => NavGrid::build_on(scene, &cfg.agent, f),
            None => NavGrid::build(scene, &cfg.agent),
        };
        let (cx, cz) = (nav.origin[0] + nav.width as f32 * nav.cell / 2.0, nav.origin[1] + nav.depth as f32 * nav.cell / 2.0);
        let side = ((nav.width.max(nav.depth) as f32 * nav.cell / cfg.map.cell) as usize + 8).max(16);
        let frame = MapFrame { center_x: cx, center_z: cz, size: side, cell: cfg.map.cell };
        let ground_truth = CategoricalMap::ground_truth(scene, frame, categories, &cfg.map, cfg.camera.camera_height, nav.floor);
        let goals = goal_cells(scene, frame, &cfg.map, nav.floor);
        NavWorld { id: id.into(), scene, spans: SpanScene::from_scene(scene), labels: scene.label_table(), categories, to_success: HashMap::new(), ground_truth, goals, nav }
    }

    /// Goal classes with at least one ground-truth cell, sorted.
    pub fn present(&self) -> Vec<GoalClass> {
        let mut k: Vec<GoalClass> = self.goals.keys().copied().collect();
        k.sort_unstable();
        k
    }

    /// World positions of goal `k`'s ground-truth cells.
    pub fn goal_points(&self, k: GoalClass) -> Vec<(f32, f32)> {
        self.goals.get(&k).map(|v| v.iter().map(|&c| self.ground_truth.frame.center(c)).collect()).unwrap_or_default()
    }

    /// Navigation cells from which stopping succeeds for goal `k`.
    pub fn success_cells(&self, k: GoalClass, cfg: &NavConfig) -> Vec<usize> {
        let gt = &self.ground_truth;
        let m = gt.frame.size;
        let goal: HashSet<u32> = self.goals.get(&k).map(|v| v.iter().copied().collect()).unwrap_or_default();
        let blocks = |cell: u32| gt.obstacle[cell as usize] >= 128 && !goal.contains(&cell);
        // Boundary goal cells suffice: the line to an interior cell passes a boundary one.
        let boundary: Vec<u32> = goal
            .iter()
            .copied()
            .filter(|&c| {
                let (r, col) = (c as usize / m, c as usize % m);
                [(r.wrapping_sub(1), col), (r + 1, col), (r, col.wrapping_sub(1)), (r, col + 1)].iter().any(|&(rr, cc)| rr >= m || cc >= m || !goal.contains(&((rr * m + cc) as u32)))
            })
            .collect();
        let reach = (cfg.success_distance / self.nav.cell).ceil() as isize;
        let mut ok = vec![false; self.nav.navigable.len()];
        for &g in &boundary {
            let (gx, gz) = gt.frame.center(g);
            let Some(gc) = self.nav.cell_of(gx, gz) else { continue };
            let (gi, gj) = ((gc % self.nav.width) as isize, (gc / self.nav.width) as isize);
            for dj in -reach..=reach {
                for di in -reach..=reach {
                    let (i, j) = (gi + di, gj + dj);
                    if i < 0 || j < 0 || i as usize >= self.nav.width || j as usize >= self.nav.depth {
                        continue;
                    }
                    let c = j as usize * self.nav.width + i as usize;
                    if ok[c] || !self.nav.navigable[c] {
                        continue;
                    }
                    let (x, z) = self.nav.center(c);
                    let d = ((x - gx).powi(2) + (z - gz).powi(2)).sqrt();
                    if d > cfg.success_distance {
                        continue;
                    }
                    let n = (d / (gt.frame.cell * 0.5)).ceil() as usize;
                    let visible = (1..n).all(|s| {
                        let t = s as f32 / n as f32;
                        gt.frame.cell_of(x + (gx - x) * t, z + (gz - z) * t).is_none_or(|cell| !blocks(cell))
                    });
                    ok[c] = visible;
                }
            }
        }
        (0..ok.len()).filter(|&c| ok[c]).collect()
    }

    /// Geodesic distance (m) to success for goal `k` from every navigation cell.
    fn success_field(&self, k: GoalClass, cfg: &NavConfig) -> Vec<f32> {
        let cells = self.success_cells(k, cfg);
        geodesic_distance(&self.nav.navigable, self.nav.width, self.nav.depth, &cells).iter().map(|v| v * self.nav.cell).collect()
    }

    /// [`Self::success_field`], cached (fill it before running episodes in parallel).
    pub fn distance_to_success(&mut self, k: GoalClass, cfg: &NavConfig) -> &[f32] {
        if !self.to_success.contains_key(&k) {
            let d = self.success_field(k, cfg);
            self.to_success.insert(k, d);
        }
        &self.to_success[&k]
    }

    /// Seeded episodes: goals drawn from `goals` (category, split) present in the scene, starts
    /// uniform over navigable cells at least `min_start_distance` from success.
    pub fn episodes(&mut self, goals: &[(GoalClass, String, String)], n: usize, seed: u64, cfg: &NavConfig) -> Vec<NavEpisode> {
        let present = self.present();
        let candidates: Vec<&(GoalClass, String, String)> = goals.iter().filter(|g| present.contains(&g.0)).collect();
        let mut out = Vec::new();
        if candidates.is_empty() {
            return out;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ crate::io::hash64(self.id.as_bytes()));
        let cells = self.nav.navigable_cells();
        for id in 0..n as u32 {
            for _attempt in 0..20 {
                let (k, name, split) = candidates[rng.random_range(0..candidates.len())];
                let dist = self.distance_to_success(*k, cfg).to_vec();
                let ok: Vec<usize> = cells.iter().copied().filter(|&c| dist[c].is_finite() && dist[c] >= cfg.min_start_distance).collect();
                if ok.is_empty() {
                    continue;
                }
                let c = ok[rng.random_range(0..ok.len())];
                let (x, z) = self.nav.center(c);
                let heading = rng.random_range(-std::f32::consts::PI..std::f32::consts::PI);
                out.push(NavEpisode { scene: self.id.clone(), id, start: Pose { x, z, heading }, goal: *k, goal_name: name.clone(), split: split.clone(), shortest: dist[c] });
                break;
            }
        }
        out
    }
}

/// What happened in one episode.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NavResult {
    pub scene: String,
    pub episode: u32,
    pub policy: String,
    pub goal: String,
    pub split: String,
    pub success: bool,
    pub spl: f64,
    /// Geodesic distance to success at the end (m).
    pub distance_to_goal: f64,
    pub steps: usize,
    pub path_length: f64,
    pub called_stop: bool,
    #[serde(skip)]
    pub trajectory: Vec<Pose>,
    /// `actions[i]` took `trajectory[i]` to `trajectory[i + 1]` (a final `stop` has no pose).
    #[serde(skip)]
    pub actions: Vec<Action>,
    #[serde(skip)]
    pub last_probabilities: Option<Vec<f32>>,
    #[serde(skip)]
    pub map: Option<CategoricalMap>,
    #[serde(skip)]
    pub long_term_goals: Vec<usize>,
}

/// Runs one episode with `policy`. `goal` is the goal embedding given to a model policy.
/// `keep` keeps the final map, probabilities and trajectory for rendering.
pub fn run_episode(world: &NavWorld, ep: &NavEpisode, policy: &GoalPolicy, goal: &[f32], cfg: &NavConfig, seed: u64, keep: bool) -> NavResult {
    run_episode_with(world, ep, policy, goal, cfg, seed, keep, 0, &mut |_| {})
}

/// [`run_episode`], calling `on_frame` with the episode so far (map, trajectory, actions,
/// probabilities, goals: as with `keep`) after every `every` steps (never when 0) — what
/// `ovexp-eval episode` renders step by step.
#[allow(clippy::too_many_arguments)]
pub fn run_episode_with(world: &NavWorld, ep: &NavEpisode, policy: &GoalPolicy, goal: &[f32], cfg: &NavConfig, seed: u64, keep: bool, every: usize, on_frame: &mut dyn FnMut(&NavResult)) -> NavResult {
    let computed;
    let dist: &[f32] = match world.to_success.get(&ep.goal) {
        Some(d) => d,
        None => {
            computed = world.success_field(ep.goal, cfg);
            &computed
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ crate::io::hash64(format!("{}/{}", ep.scene, ep.id).as_bytes()));
    let frame = MapFrame { center_x: ep.start.x, center_z: ep.start.z, size: cfg.map.size, cell: cfg.map.cell };
    let mut map = CategoricalMap::new(frame, world.categories);
    let (mut hits, mut scratch) = (Vec::new(), FrameCounts::default());
    let floor = world.nav.floor;
    // The goal detector: cells where the camera saw an instance of the goal class (an oracle
    // open-vocabulary detector; for training categories it marks what the map's channel marks).
    let mut detected: std::collections::BTreeSet<u32> = Default::default();
    let cat_lo = floor + cfg.map.category_min;
    let mut observe = |map: &mut CategoricalMap, detected: &mut std::collections::BTreeSet<u32>, pose: Pose| {
        hits.clear();
        sensor::render(&world.spans, &cfg.camera, pose, floor, &mut hits);
        map.integrate(&cfg.map, cfg.camera.camera_height, &hits, &world.labels, floor, (pose.x, pose.z), &mut scratch);
        for h in hits.iter().filter(|h| h.y >= cat_lo) {
            if world.labels.get(h.id as usize).and_then(GoalClass::of) == Some(ep.goal) {
                detected.extend(map.frame.cell_of(h.x, h.z));
            }
        }
    };
    let mut pose = ep.start;
    observe(&mut map, &mut detected, pose);
    let mut trajectory = vec![pose];
    let mut actions = Vec::new();
    let mut nav = Navigator::default();
    let (mut ltg, mut since_goal) = (None::<usize>, 0usize);
    let mut path = 0.0f64;
    let mut called_stop = false;
    let mut last_prob = None;
    let mut goals_chosen = Vec::new();
    let mut stuck = 0usize;
    let mut steps = 0;
    let mut visited = Visited::new(map.frame.size / COARSE, cfg.visited_radius / (cfg.map.cell * COARSE as f32));
    while steps < cfg.max_steps {
        let m = map.frame.size;
        let Some(agent_cell) = map.frame.cell_of(pose.x, pose.z).map(|c| c as usize) else { break };
        let mut coarse = Coarse::new(&map, &nav.collisions);
        let agent = coarse.of(agent_cell, m);
        coarse.free(agent);
        visited.visit(agent);
        coarse.add_visited(&visited);
        // The goal detected: go there and stop when close.
        let seen: Vec<u32> = detected.iter().copied().collect();
        let action = if !seen.is_empty() {
            let near = seen.iter().map(|&c| {
                let (x, z) = map.frame.center(c);
                ((x - pose.x).powi(2) + (z - pose.z).powi(2)).sqrt()
            });
            if near.fold(f32::INFINITY, f32::min) <= cfg.stop_distance {
                Some(Action::Stop)
            } else {
                // Walk to where stopping would be allowed: planning cells within the stop
                // distance of the goal (the object's own cells are obstacles).
                let targets = coarse.near(seen.iter().map(|&c| coarse.of(c as usize, m)), cfg.stop_distance - coarse.cell);
                nav.act(&coarse, &map, pose, agent, &targets)
            }
        } else {
            None
        };
        // Explore: the goal is not on the map yet, or no place near it is reachable.
        let action = if let Some(a) = action {
            a
        } else {
            let reached = ltg.is_some_and(|g| {
                let (x, z) = map.frame.center(coarse.center(g, m) as u32);
                ((x - pose.x).powi(2) + (z - pose.z).powi(2)).sqrt() <= cfg.goal_reached
            });
            if ltg.is_none() || since_goal >= cfg.goal_every || reached {
                coarse.exclude_near(agent, cfg.goal_reached);
                let (g, prob) = long_term_goal(policy, &map, &coarse, agent, goal, &mut rng);
                ltg = g;
                since_goal = 0;
                if keep {
                    if let Some(g) = g {
                        goals_chosen.push(coarse.center(g, m));
                    }
                    if prob.is_some() {
                        last_prob = prob;
                    }
                }
            }
            since_goal += 1;
            match ltg {
                Some(g) => match nav.act(&coarse, &map, pose, agent, &[g]) {
                    Some(a) => a,
                    None => {
                        ltg = None;
                        Action::TurnLeft
                    }
                },
                None => Action::TurnLeft,
            }
        };
        steps += 1;
        if action == Action::Stop {
            called_stop = true;
            if keep {
                actions.push(action);
            }
            break;
        }
        // Stuck against something the map does not show: turn away.
        let action = if stuck >= 3 {
            stuck = 0;
            ltg = None;
            if rng.random_bool(0.5) { Action::TurnLeft } else { Action::TurnRight }
        } else {
            action
        };
        let (p, collided) = world.nav.step(pose, action, &cfg.agent);
        if collided {
            stuck += 1;
            nav.collided(&coarse, &map, pose, agent);
        } else {
            stuck = 0;
        }
        path += (((p.x - pose.x).powi(2) + (p.z - pose.z).powi(2)) as f64).sqrt();
        pose = p;
        observe(&mut map, &mut detected, pose);
        if keep {
            trajectory.push(pose);
            actions.push(action);
        }
        if every > 0 && steps % every == 0 {
            let kept = (trajectory.clone(), actions.clone(), last_prob.clone(), map.clone(), goals_chosen.clone());
            on_frame(&finish(world, ep, policy, dist, pose, false, path, steps, Some(kept)));
        }
    }
    finish(world, ep, policy, dist, pose, called_stop, path, steps, keep.then_some((trajectory, actions, last_prob, map, goals_chosen)))
}

type Kept = (Vec<Pose>, Vec<Action>, Option<Vec<f32>>, CategoricalMap, Vec<usize>);

/// The result of an episode ending (or paused) at `pose` after `steps`.
#[allow(clippy::too_many_arguments)]
fn finish(world: &NavWorld, ep: &NavEpisode, policy: &GoalPolicy, dist: &[f32], pose: Pose, called_stop: bool, path: f64, steps: usize, kept: Option<Kept>) -> NavResult {
    let end = world.nav.cell_of(pose.x, pose.z).map(|c| dist[c]).unwrap_or(f32::INFINITY);
    let success = called_stop && end == 0.0;
    let shortest = ep.shortest as f64;
    let (trajectory, actions, last_probabilities, map, long_term_goals) = match kept {
        Some((t, a, p, m, g)) => (t, a, p, Some(m), g),
        None => Default::default(),
    };
    NavResult {
        scene: ep.scene.clone(),
        episode: ep.id,
        policy: policy.name(),
        goal: ep.goal_name.clone(),
        split: ep.split.clone(),
        success,
        spl: spl(success, shortest, path),
        distance_to_goal: if end.is_finite() { end as f64 } else { shortest },
        steps,
        path_length: path,
        called_stop,
        trajectory,
        actions,
        last_probabilities,
        map,
        long_term_goals,
    }
}

/// Success weighted by path length (Anderson et al. 2018): `S · ℓ / max(p, ℓ)` for shortest
/// path length `ℓ` and the agent's path length `p`.
pub fn spl(success: bool, shortest: f64, path: f64) -> f64 {
    if success && shortest.is_finite() { shortest / path.max(shortest).max(1e-9) } else { 0.0 }
}

/// Mean Success, SPL and distance to goal of a set of results, each with its 95 % bootstrap
/// interval over episodes ([`super::stats`]), and — for a policy other than FBE — the paired
/// difference to FBE on the same episodes.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct NavSummary {
    pub episodes: usize,
    pub success: f64,
    pub spl: f64,
    pub distance_to_goal: f64,
    #[serde(default)]
    pub success_ci: Interval,
    #[serde(default)]
    pub spl_ci: Interval,
    #[serde(default)]
    pub distance_to_goal_ci: Interval,
    /// This policy minus FBE on the same episodes (`None` for FBE itself).
    #[serde(default)]
    pub vs_fbe: Option<PairedNav>,
}

/// A policy against FBE on the same episodes: differences of the means and the SPL ratio, each
/// with its paired bootstrap interval.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct PairedNav {
    pub episodes: usize,
    pub success_diff: Interval,
    pub spl_diff: Interval,
    /// `mean SPL / mean SPL of FBE`, pairs resampled together.
    pub spl_ratio: Interval,
}

impl NavSummary {
    pub fn of<'a>(results: impl IntoIterator<Item = &'a NavResult>) -> Self {
        let results: Vec<&NavResult> = results.into_iter().collect();
        let success: Vec<f64> = results.iter().map(|r| r.success as u8 as f64).collect();
        let spl: Vec<f64> = results.iter().map(|r| r.spl).collect();
        let dtg: Vec<f64> = results.iter().map(|r| r.distance_to_goal).collect();
        let (success_ci, spl_ci, distance_to_goal_ci) = (stats::mean_interval(&success, 1), stats::mean_interval(&spl, 2), stats::mean_interval(&dtg, 3));
        NavSummary {
            episodes: results.len(),
            success: success_ci.mean,
            spl: spl_ci.mean,
            distance_to_goal: distance_to_goal_ci.mean,
            success_ci,
            spl_ci,
            distance_to_goal_ci,
            vs_fbe: None,
        }
    }

    /// Adds the paired comparison with `fbe`'s results on the same episodes (matched by scene,
    /// episode id and split; episodes FBE did not run are left out).
    pub fn paired_with<'a>(mut self, mine: impl IntoIterator<Item = &'a NavResult>, fbe: &[NavResult]) -> Self {
        let by_key: HashMap<(&str, u32, &str), &NavResult> = fbe.iter().map(|r| ((r.scene.as_str(), r.episode, r.split.as_str()), r)).collect();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for r in mine {
            if let Some(f) = by_key.get(&(r.scene.as_str(), r.episode, r.split.as_str())) {
                a.push(r);
                b.push(*f);
            }
        }
        if a.is_empty() {
            return self;
        }
        let succ = |v: &[&NavResult]| v.iter().map(|r| r.success as u8 as f64).collect::<Vec<_>>();
        let spl = |v: &[&NavResult]| v.iter().map(|r| r.spl).collect::<Vec<_>>();
        self.vs_fbe = Some(PairedNav {
            episodes: a.len(),
            success_diff: stats::paired_difference(&succ(&a), &succ(&b), 4),
            spl_diff: stats::paired_difference(&spl(&a), &spl(&b), 5),
            spl_ratio: stats::ratio_interval(&spl(&a), &spl(&b), 6),
        });
        self
    }
}
