//! Closed-loop ObjectNav in our simulator: episodes (seeded start and goal, exact geodesic
//! shortest path to the nearest success cell), the agent loop (map with the factory's sensor and
//! mapping; the factory's explorer ([`crate::plan::Explorer`]) with the policy's long-term
//! goals; once the goal is detected, walk to it and stop), and the metrics Success, SPL and
//! distance to goal. What class the camera's hits carry, for the map and the goal detector, is
//! the world's [`Detector`]: the oracle by default, or a noisy one ([`super::detector`]).
//!
//! Success has two rules ([`SuccessRule`]). Ours (seeded episodes on our scenes): stop within
//! 1 m of an instance of the goal category with a line of sight to it — the paper's wording,
//! precomputed per goal on the navigation grid from the ground-truth map (navigable cells within
//! 1 m of a goal cell whose straight line to it crosses no obstacle other than the goal object).
//! Habitat's (episodes of a Habitat episode file): stop within the task's success distance
//! (0.1 m) of a view point of a goal instance, the file's `view_points`.

use std::collections::{BTreeSet, HashMap, HashSet};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::detector::{Detector, FrameLabels};
use super::openvocab::FeatureSensor;
use super::policy::{GoalInput, GoalPolicy, long_term_goal_with};
use super::stats::{self, Design, Interval, Ratio};
use crate::mapping::{CategoricalMap, FrameCounts, Level, MapConfig, MapFrame};
use crate::plan::{ExploreConfig, Explorer, Step};
use crate::scene::{Band, Scene, Storey};
use crate::sim::sensor::{self, CameraConfig, SpanScene};
use crate::sim::{Action, AgentConfig, NavGrid, Pose, geodesic_distance};
use crate::vocab::Label;

/// Closed-loop settings (ObjectNav HM3D values; PEANUT's planner constants).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NavConfig {
    pub max_steps: usize,
    /// Our rule ([`SuccessRule::Ours`]): stop within this distance of the goal with line of
    /// sight = success (m).
    pub success_distance: f32,
    /// The rule of Habitat episode files ([`SuccessRule::ViewPoints`], 0.1 m: habitat-lab's
    /// ObjectNav task config).
    pub habitat_rule: SuccessRule,
    /// The agent calls stop when its map shows the goal category this close (m).
    pub stop_distance: f32,
    /// Episodes start at least this far (geodesic) from success (m).
    pub min_start_distance: f32,
    /// Eq. 6's distance scale λ (m): a long-term goal maximises `P · exp(−d / λ)` (PEANUT's
    /// `dist_weight_temperature` 500 cm; the paper gives no value). Larger trusts the
    /// prediction over the distance.
    pub lambda: f32,
    /// The explorer (the map factory's: long-term goal interval, arrival distance, …).
    pub explore: ExploreConfig,
    pub agent: AgentConfig,
    pub camera: CameraConfig,
    pub map: MapConfig,
}

impl Default for NavConfig {
    fn default() -> Self {
        NavConfig {
            max_steps: 500,
            success_distance: 1.0,
            habitat_rule: SuccessRule::HABITAT_OBJECTNAV,
            stop_distance: 0.8,
            min_start_distance: 1.5,
            lambda: crate::plan::LAMBDA,
            explore: ExploreConfig::default(),
            agent: AgentConfig::default(),
            camera: CameraConfig::default(),
            map: MapConfig::default(),
        }
    }
}

impl NavConfig {
    /// Checks the values that would make an evaluation meaningless, naming the setting.
    pub fn validate(&self) -> crate::Result<()> {
        match self.habitat_rule {
            SuccessRule::ViewPoints { distance } if distance.is_finite() && distance > 0.0 => {}
            rule => return Err(crate::Error::Config(format!("habitat_rule = {rule:?}: Habitat episodes need a view-point rule with a distance > 0 m (habitat-lab ObjectNav: 0.1)"))),
        }
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            return Err(crate::Error::Config(format!("lambda = {} m: Eq. 6's distance scale must be a finite number of metres > 0 (PEANUT: 5)", self.lambda)));
        }
        self.explore.validate().map_err(crate::Error::Config)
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
    /// A goal name outside the vocabulary (an HM3D-OVON goal): entry `n` of the evaluation's
    /// list of such names ([`super::habitat::NamedGoals`]); its instances are those of the scene
    /// with that raw name in `semantic.txt`. `other` on the agent's map, like an unseen goal.
    Named(u16),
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
/// between `category_min` above the floor and the top of the storey's band `band` (3 m above
/// the floor for the top storey: the heights the agent's map labels).
pub fn goal_cells(scene: &Scene, frame: MapFrame, cfg: &MapConfig, floor: f32, band: Band) -> HashMap<GoalClass, Vec<u32>> {
    let labels = scene.label_table();
    cells_where(scene, frame, cfg, floor, band, |v| labels.get(v as usize).and_then(GoalClass::of))
}

/// [`goal_cells`] with the class of an instance id given by `class_of`.
fn cells_where(scene: &Scene, frame: MapFrame, cfg: &MapConfig, floor: f32, band: Band, class_of: impl Fn(u16) -> Option<GoalClass>) -> HashMap<GoalClass, Vec<u32>> {
    let g = &scene.grid;
    let yi = |h: f32| (((h - g.origin[1]) / g.size).floor().max(0.0) as usize).min(g.dims[1]);
    let lo = yi(floor + cfg.category_min);
    let hi = yi(band.top_or(floor + 3.0)).max(lo);
    let mut sets: HashMap<GoalClass, HashSet<u32>> = HashMap::new();
    for z in 0..g.dims[2] {
        for x in 0..g.dims[0] {
            let (wx, wz) = (g.origin[0] + (x as f32 + 0.5) * g.size, g.origin[2] + (z as f32 + 0.5) * g.size);
            let Some(cell) = frame.cell_of(wx, wz) else {
                continue;
            };
            for &v in &g.column(x, z)[lo..hi] {
                if let Some(k) = class_of(v) {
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

/// How an episode's success is judged.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SuccessRule {
    /// Ours: stop within [`NavConfig::success_distance`] (1 m) of an instance of the goal
    /// category with a line of sight to it (the paper's "within 1 m of the object and in view",
    /// on our ground truth).
    #[default]
    Ours,
    /// Habitat ObjectNav's: stop within `distance` (m; 0.1 in habitat-lab's
    /// `config/habitat/task/objectnav.yaml`, `success.success_distance`, with
    /// `distance_to_goal.distance_to: VIEW_POINTS`) of a view point of a goal instance.
    ViewPoints { distance: f32 },
}

impl SuccessRule {
    /// Habitat ObjectNav's rule ([`super::episodes::OBJECTNAV_SUCCESS_DISTANCE`]).
    pub const HABITAT_OBJECTNAV: SuccessRule = SuccessRule::ViewPoints { distance: super::episodes::OBJECTNAV_SUCCESS_DISTANCE };

    /// What the rule is, for tables and `eval.json`.
    pub fn describe(&self, ours: f32) -> String {
        match self {
            SuccessRule::Ours => format!("ours: stop within {ours} m of a goal instance with a line of sight (not Habitat's rule)"),
            SuccessRule::ViewPoints { distance } => format!("Habitat's: stop within {distance} m of a view point of a goal instance (the episode file's view_points)"),
        }
    }

    fn is_ours(&self) -> bool {
        *self == SuccessRule::Ours
    }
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
    /// The shortest path SPL divides by (m): our exact geodesic to success, or for a Habitat
    /// episode the file's `info.geodesic_distance`.
    pub shortest: f32,
    #[serde(default, skip_serializing_if = "SuccessRule::is_ours")]
    pub rule: SuccessRule,
    /// A Habitat episode's `episode_id` in its file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file_episode_id: Option<String>,
    /// A Habitat episode's shortest path recomputed on our grid (geodesic to the nearest cell
    /// within the success distance of a view point), as a check of the file's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub recomputed_shortest: Option<f32>,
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
    /// View points `(x, z)` of the goal classes of Habitat episodes on this storey: where
    /// stopping succeeds under [`SuccessRule::ViewPoints`].
    view_points: HashMap<GoalClass, (u64, Vec<(f32, f32)>)>,
    /// The instance ids of each [`GoalClass::Named`] goal.
    named: HashMap<GoalClass, Vec<u16>>,
    map_config: MapConfig,
    /// What class the agent's camera hits on instances carry in this world's episodes, for its
    /// map and its goal detector: the oracle (true classes) unless set
    /// ([`super::detector`]; the evaluation sets the study's on every world).
    pub detector: Detector,
}

impl<'a> NavWorld<'a> {
    /// The world on the scene's lowest storey.
    pub fn new(id: &str, scene: &'a Scene, categories: usize, cfg: &NavConfig) -> Self {
        Self::with_grid(id, scene, categories, cfg, NavGrid::build(scene, &cfg.agent))
    }

    /// The world on the storey whose floor is nearest to height `floor` (world y).
    pub fn on_floor(id: &str, scene: &'a Scene, categories: usize, cfg: &NavConfig, floor: f32) -> Self {
        Self::with_grid(id, scene, categories, cfg, NavGrid::build_on(scene, &cfg.agent, floor))
    }

    /// The world on storey `storey` of the scene.
    pub fn on_storey(id: &str, scene: &'a Scene, categories: usize, cfg: &NavConfig, storey: &Storey) -> Self {
        Self::with_grid(id, scene, categories, cfg, NavGrid::for_storey(scene, storey, &cfg.agent))
    }

    fn with_grid(id: &str, scene: &'a Scene, categories: usize, cfg: &NavConfig, nav: NavGrid) -> Self {
        let (cx, cz) = (nav.origin[0] + nav.width as f32 * nav.cell / 2.0, nav.origin[1] + nav.depth as f32 * nav.cell / 2.0);
        let side = ((nav.width.max(nav.depth) as f32 * nav.cell / cfg.map.cell) as usize + 8).max(16);
        let frame = MapFrame { center_x: cx, center_z: cz, size: side, cell: cfg.map.cell };
        let ground_truth = CategoricalMap::ground_truth(scene, frame, categories, &cfg.map, cfg.camera.camera_height, nav.floor, nav.band);
        let goals = goal_cells(scene, frame, &cfg.map, nav.floor, nav.band);
        NavWorld {
            id: id.into(),
            scene,
            spans: SpanScene::from_scene(scene),
            labels: scene.label_table(),
            categories,
            to_success: HashMap::new(),
            ground_truth,
            goals,
            view_points: HashMap::new(),
            named: HashMap::new(),
            map_config: cfg.map.clone(),
            nav,
            detector: Detector::oracle(),
        }
    }

    /// This world with `detector` labelling its episodes' camera hits.
    pub fn with_detector(mut self, detector: Detector) -> Self {
        self.detector = detector;
        self
    }

    /// Makes named goal `k` ([`GoalClass::Named`]) the instances `ids` of the scene: what the
    /// detector looks for and, on this storey, its ground-truth cells. Returns how many cells.
    pub fn set_named_goal(&mut self, k: GoalClass, mut ids: Vec<u16>) -> usize {
        ids.sort_unstable();
        ids.dedup();
        let frame = self.ground_truth.frame;
        let cells = cells_where(self.scene, frame, &self.map_config, self.nav.floor, self.nav.band, |v| ids.binary_search(&v).is_ok().then_some(k));
        let n = cells.get(&k).map_or(0, Vec::len);
        self.goals.remove(&k);
        self.goals.extend(cells);
        self.to_success.remove(&k);
        self.named.insert(k, ids);
        n
    }

    /// Whether named goal `k`'s instances are set ([`Self::set_named_goal`]).
    pub fn has_named_goal(&self, k: GoalClass) -> bool {
        self.named.contains_key(&k)
    }

    /// Whether instance `id` is one of goal `k`'s.
    pub fn is_goal_instance(&self, id: u16, k: GoalClass) -> bool {
        match k {
            GoalClass::Named(_) => self.named.get(&k).is_some_and(|ids| ids.binary_search(&id).is_ok()),
            _ => self.labels.get(id as usize).and_then(GoalClass::of) == Some(k),
        }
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

    /// [`GoalPolicy::Oracle`]'s goal input for goal `k`: the
    /// world positions of its ground-truth cells, `[x0, z0, x1, z1, …]`.
    pub fn oracle_goal(&self, k: GoalClass) -> Vec<f32> {
        self.goal_points(k).into_iter().flat_map(|(x, z)| [x, z]).collect()
    }

    /// Sets the view points (world `[x, y, z]`) of goal `k` for Habitat episodes: those whose
    /// floor height `y` lies in this storey's band, i.e. where stopping succeeds on this storey.
    /// Returns how many were kept; goal `k`'s success field is recomputed from them.
    /// `source` identifies where the points came from (the episode's category and children):
    /// [`Self::view_point_count`] answers only for the same source.
    pub fn set_view_points(&mut self, k: GoalClass, source: u64, points: impl IntoIterator<Item = [f32; 3]>) -> usize {
        let band = self.nav.band;
        let mut kept: Vec<(f32, f32)> = points.into_iter().filter(|p| band.contains(p[1])).map(|p| (p[0], p[2])).collect();
        kept.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        kept.dedup();
        self.to_success.remove(&k);
        let n = kept.len();
        self.view_points.insert(k, (source, kept));
        n
    }

    /// How many view points goal `k` has on this storey from `source` (`None` until they are
    /// set from it).
    pub fn view_point_count(&self, k: GoalClass, source: u64) -> Option<usize> {
        self.view_points.get(&k).filter(|v| v.0 == source).map(|v| v.1.len())
    }

    /// Distance (m, horizontal) from `(x, z)` to the nearest view point of goal `k` on this
    /// storey; infinite when it has none.
    pub fn view_point_distance(&self, k: GoalClass, x: f32, z: f32) -> f32 {
        self.view_points.get(&k).into_iter().flat_map(|v| &v.1).map(|&(vx, vz)| ((vx - x).powi(2) + (vz - z).powi(2)).sqrt()).fold(f32::INFINITY, f32::min)
    }

    /// Whether stopping at `pose` succeeds for goal `k` under `rule` (ours: a success cell).
    pub fn stop_succeeds(&self, k: GoalClass, rule: SuccessRule, pose: Pose, dist: &[f32]) -> bool {
        match rule {
            SuccessRule::Ours => self.nav.cell_of(pose.x, pose.z).is_some_and(|c| dist[c] == 0.0),
            SuccessRule::ViewPoints { distance } => self.view_point_distance(k, pose.x, pose.z) < distance,
        }
    }

    /// Navigation cells from which stopping succeeds for goal `k`: with view points set, the
    /// navigable cells whose centre lies within the episode rule's distance of one.
    pub fn success_cells(&self, k: GoalClass, cfg: &NavConfig) -> Vec<usize> {
        if let Some((_, points)) = self.view_points.get(&k) {
            let SuccessRule::ViewPoints { distance } = cfg.habitat_rule else {
                unreachable!("NavConfig::habitat_rule is always a view-point rule")
            };
            // the cell holding a view point always counts: the agent can stand on it
            let reach = distance.max(self.nav.cell * std::f32::consts::FRAC_1_SQRT_2);
            let mut ok = vec![false; self.nav.navigable.len()];
            for &(vx, vz) in points {
                for (c, _) in self.nav.cells_near(vx, vz, reach) {
                    ok[c] |= self.nav.navigable[c];
                }
            }
            return (0..ok.len()).filter(|&c| ok[c]).collect();
        }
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
                [(r.wrapping_sub(1), col), (r + 1, col), (r, col.wrapping_sub(1)), (r, col + 1)]
                    .iter()
                    .any(|&(rr, cc)| rr >= m || cc >= m || !goal.contains(&((rr * m + cc) as u32)))
            })
            .collect();
        let mut ok = vec![false; self.nav.navigable.len()];
        for &g in &boundary {
            let (gx, gz) = gt.frame.center(g);
            for (c, d) in self.nav.cells_near(gx, gz, cfg.success_distance) {
                if ok[c] || !self.nav.navigable[c] {
                    continue;
                }
                let (x, z) = self.nav.center(c);
                let n = (d / (gt.frame.cell * 0.5)).ceil() as usize;
                let visible = (1..n).all(|s| {
                    let t = s as f32 / n as f32;
                    gt.frame.cell_of(x + (gx - x) * t, z + (gz - z) * t).is_none_or(|cell| !blocks(cell))
                });
                ok[c] = visible;
            }
        }
        (0..ok.len()).filter(|&c| ok[c]).collect()
    }

    /// Geodesic distance (m) to success for goal `k` from every navigation cell.
    fn success_field(&self, k: GoalClass, cfg: &NavConfig) -> Vec<f32> {
        let cells = self.success_cells(k, cfg);
        geodesic_distance(&self.nav.navigable, self.nav.width, self.nav.depth, &cells).iter().map(|v| v * self.nav.cell).collect()
    }

    /// `success_field`, cached (fill it before running episodes in parallel).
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
        // (storey 0 draws what a single-storey world always drew)
        let storey = self.nav.storey.unwrap_or(0) as u64;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ crate::io::hash64(self.id.as_bytes()) ^ storey.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        // starts at floor level: never on stairs
        let cells = self.nav.start_cells();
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
                out.push(NavEpisode {
                    scene: self.id.clone(),
                    id,
                    start: Pose { x, z, heading },
                    goal: *k,
                    goal_name: name.clone(),
                    split: split.clone(),
                    shortest: dist[c],
                    rule: SuccessRule::Ours,
                    file_episode_id: None,
                    recomputed_shortest: None,
                });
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
    /// The map and the map cell the window was centred on of [`Self::last_probabilities`]
    /// (what the policy was asked; `ovexp-eval episode` saves both for cross-checks).
    #[serde(skip)]
    pub last_prediction_input: Option<(CategoricalMap, usize)>,
    #[serde(skip)]
    pub map: Option<CategoricalMap>,
    #[serde(skip)]
    pub long_term_goals: Vec<usize>,
}

/// Runs one episode with `policy`. `goal` is the goal embedding given to a model policy.
/// `keep` keeps the final map, probabilities and trajectory for rendering.
///
/// # Errors
/// When the policy's prediction cannot be ranked (NaN; [`super::policy::long_term_goal`]).
pub fn run_episode(world: &NavWorld, ep: &NavEpisode, policy: &GoalPolicy, goal: &GoalInput, cfg: &NavConfig, seed: u64, keep: bool) -> crate::Result<NavResult> {
    run_episode_with(world, ep, policy, goal, cfg, seed, Recording { keep, every: 0, on_frame: &mut |_| {} })
}

/// What [`run_episode_with`] keeps of an episode for rendering.
pub struct Recording<'f> {
    /// Keep the map, trajectory, actions, probabilities and long-term goals.
    pub keep: bool,
    /// Call `on_frame` with the episode so far after every this many steps (never when 0).
    pub every: usize,
    pub on_frame: &'f mut dyn FnMut(&NavResult),
}

/// The seed of an episode's explorer: the factory's [`crate::plan::explorer_seed`] of
/// `seed ^ hash(scene/id)`, so the evaluation's FBE agent and a factory episode with that
/// episode seed walk the same path from the same start.
pub fn episode_explorer_seed(seed: u64, ep: &NavEpisode) -> u64 {
    crate::plan::explorer_seed(seed ^ crate::io::hash64(format!("{}/{}", ep.scene, ep.id).as_bytes()))
}

/// [`run_episode`], calling `rec.on_frame` with the episode so far (map, trajectory, actions,
/// probabilities, goals: as with `keep`) every `rec.every` steps — what `ovexp-eval episode`
/// renders step by step.
pub fn run_episode_with(world: &NavWorld, ep: &NavEpisode, policy: &GoalPolicy, goal: &GoalInput, cfg: &NavConfig, seed: u64, rec: Recording) -> crate::Result<NavResult> {
    let computed;
    let dist: &[f32] = match world.to_success.get(&ep.goal) {
        Some(d) => d,
        None => {
            computed = world.success_field(ep.goal, cfg);
            &computed
        }
    };
    let detector_key = Detector::episode_key(seed, &ep.scene, &ep.split, ep.id);
    let sensor = match policy {
        GoalPolicy::OpenVocab(_, m) => Some(FeatureSensor::new(&m.vocabulary, world.scene, detector_key, cfg.map.size)),
        _ => None,
    };
    let mut run = EpisodeRun::start(world, ep, cfg, episode_explorer_seed(seed, ep), detector_key, sensor);
    while run.steps < cfg.max_steps {
        let Some((action, plan)) = run.decide(policy, goal, rec.keep)? else {
            break;
        };
        run.steps += 1;
        if action == Action::Stop {
            run.called_stop = true;
            if rec.keep {
                run.trace.actions.push(action);
            }
            break;
        }
        run.act(action, &plan, rec.keep);
        if rec.every > 0 && run.steps % rec.every == 0 {
            (rec.on_frame)(&run.result(policy, dist, Some(run.trace.clone())));
        }
    }
    let kept = rec.keep.then(|| std::mem::take(&mut run.trace));
    Ok(run.result(policy, dist, kept))
}

/// What an episode keeps for rendering (its map is cloned when the trace is handed out).
#[derive(Clone, Default)]
struct Trace {
    trajectory: Vec<Pose>,
    actions: Vec<Action>,
    last_probabilities: Option<Vec<f32>>,
    last_prediction_input: Option<(CategoricalMap, usize)>,
    long_term_goals: Vec<usize>,
}

/// An episode in progress: the agent's map, what its goal detector saw, its pose and path.
struct EpisodeRun<'w> {
    world: &'w NavWorld<'w>,
    ep: &'w NavEpisode,
    cfg: &'w NavConfig,
    map: CategoricalMap,
    /// Cells where the world's detector reported an instance of the goal class (an
    /// open-vocabulary detector; for training categories it marks what the map's channel marks).
    detected: BTreeSet<u32>,
    hits: Vec<sensor::Hit>,
    /// The key of this episode's detector draws ([`Detector::episode_key`]).
    detector_key: u64,
    /// The current frame's labels of a noisy detector.
    frame_labels: FrameLabels,
    scratch: FrameCounts,
    /// The dense-feature sensor and its Eq. 2 map, for a policy reading open-vocabulary maps.
    features: Option<FeatureSensor<'w>>,
    explorer: Explorer,
    pose: Pose,
    path: f64,
    steps: usize,
    called_stop: bool,
    trace: Trace,
}

impl<'w> EpisodeRun<'w> {
    fn start(world: &'w NavWorld<'w>, ep: &'w NavEpisode, cfg: &'w NavConfig, explorer_seed: u64, detector_key: u64, features: Option<FeatureSensor<'w>>) -> Self {
        let frame = MapFrame { center_x: ep.start.x, center_z: ep.start.z, size: cfg.map.size, cell: cfg.map.cell };
        let mut run = EpisodeRun {
            world,
            ep,
            cfg,
            map: CategoricalMap::new(frame, world.categories),
            detected: BTreeSet::new(),
            hits: Vec::new(),
            detector_key,
            frame_labels: FrameLabels::default(),
            scratch: FrameCounts::default(),
            features,
            explorer: Explorer::new(cfg.explore, cfg.camera.max_depth, explorer_seed),
            pose: ep.start,
            path: 0.0,
            steps: 0,
            called_stop: false,
            trace: Trace { trajectory: vec![ep.start], ..Trace::default() },
        };
        run.observe();
        run
    }

    /// Renders the camera at the current pose into the map and the goal detector, each hit
    /// labelled as the world's detector reports it in this frame (frame = steps taken so far).
    fn observe(&mut self) {
        let (world, cfg, pose) = (self.world, self.cfg, self.pose);
        let feet = world.nav.height_at(pose.x, pose.z);
        let band = world.nav.band;
        self.hits.clear();
        sensor::render(&world.spans, &cfg.camera, pose, feet, &mut self.hits);
        let labels = world.detector.frame_labels(self.detector_key, self.steps as u64, &self.hits, &world.labels, &mut self.frame_labels);
        let level = Level { feet, band };
        self.map.integrate(&cfg.map, cfg.camera.camera_height, &self.hits, labels, level, (pose.x, pose.z), &mut self.scratch);
        if let Some(sensor) = self.features.as_mut() {
            sensor.observe(&self.hits, self.steps as u64, &cfg.map, &self.map.frame, level);
        }
        // the goal detector sees what the map labels, where it labels it
        for h in &self.hits {
            let Some(cell) = crate::embed::langmap::feature_cell(&self.map.frame, &cfg.map, level, h.x, h.y, h.z) else { continue };
            let is_goal = match self.ep.goal {
                // a named (open-vocabulary) goal is missed at the detector's rate; it has no
                // confusable partner
                GoalClass::Named(_) => world.is_goal_instance(h.id, self.ep.goal) && !world.detector.misses(self.detector_key, self.steps as u64, h.id),
                goal => labels.get(h.id as usize).and_then(GoalClass::of) == Some(goal),
            };
            if is_goal {
                self.detected.insert(cell);
            }
        }
    }

    /// The next action (`None` when the agent left its map): once the goal is detected, walk
    /// to a place near it and stop there; otherwise explore with `policy`'s long-term goals.
    /// An error when the policy's prediction cannot be ranked ([`super::policy::long_term_goal`]).
    fn decide(&mut self, policy: &GoalPolicy, goal: &GoalInput, keep: bool) -> crate::Result<Option<(Action, Step)>> {
        let Some(mut plan) = self.explorer.begin(&self.map, self.pose) else {
            return Ok(None);
        };
        let mut failure = None;
        let action = self.towards_detected(&plan).unwrap_or_else(|| {
            let m = self.map.frame.size;
            let map = &self.map;
            let features = self.features.as_ref().map(|f| &f.counts);
            let mut prob = None;
            let mut center = 0;
            let (action, chose) =
                self.explorer.explore(&mut plan, map, self.pose, &mut |grid, agent, rng| match long_term_goal_with(policy, map, features, grid, agent, goal, self.cfg.lambda, rng) {
                    Ok((g, p)) => {
                        prob = p;
                        center = grid.center(agent, m);
                        g
                    }
                    Err(e) => {
                        failure.get_or_insert(e);
                        None
                    }
                });
            if keep && chose {
                self.trace.long_term_goals.extend(self.explorer.goal().map(|g| plan.grid.center(g, m)));
                if prob.is_some() {
                    self.trace.last_probabilities = prob;
                    self.trace.last_prediction_input = Some((map.clone(), center));
                }
            }
            action
        });
        if let Some(e) = failure {
            return Err(e);
        }
        Ok(Some((self.explorer.finish(action), plan)))
    }

    /// Stop when the map shows the goal within the stop distance, else walk to where stopping
    /// would be allowed (planning cells within the stop distance of the goal: the object's own
    /// cells are obstacles); `None` while the goal is not detected or no such place is reachable.
    fn towards_detected(&mut self, plan: &Step) -> Option<Action> {
        if self.detected.is_empty() {
            return None;
        }
        let (map, pose) = (&self.map, self.pose);
        let near = self.detected.iter().map(|&c| {
            let (x, z) = map.frame.center(c);
            ((x - pose.x).powi(2) + (z - pose.z).powi(2)).sqrt()
        });
        if near.fold(f32::INFINITY, f32::min) <= self.cfg.stop_distance {
            return Some(Action::Stop);
        }
        let m = map.frame.size;
        let targets = plan.grid.near(self.detected.iter().map(|&c| plan.grid.of(c as usize, m)), self.cfg.stop_distance - plan.grid.cell);
        self.explorer.walk_to(plan, map, pose, &targets)
    }

    /// Runs `action` in the simulator, then observes.
    fn act(&mut self, action: Action, plan: &Step, keep: bool) {
        let (p, collided) = self.world.nav.step(self.pose, action, &self.cfg.agent);
        self.explorer.outcome(plan, &self.map, self.pose, collided);
        self.path += (((p.x - self.pose.x).powi(2) + (p.z - self.pose.z).powi(2)) as f64).sqrt();
        self.pose = p;
        self.observe();
        if keep {
            self.trace.trajectory.push(p);
            self.trace.actions.push(action);
        }
    }

    /// The result of the episode ending (or paused) now; `kept` is the trace to hand out.
    fn result(&self, policy: &GoalPolicy, dist: &[f32], kept: Option<Trace>) -> NavResult {
        let end = self.world.nav.cell_of(self.pose.x, self.pose.z).map(|c| dist[c]).unwrap_or(f32::INFINITY);
        let success = self.called_stop && self.world.stop_succeeds(self.ep.goal, self.ep.rule, self.pose, dist);
        let shortest = self.ep.shortest as f64;
        let map = kept.is_some().then(|| self.map.clone());
        let t = kept.unwrap_or_default();
        NavResult {
            scene: self.ep.scene.clone(),
            episode: self.ep.id,
            policy: policy.name(),
            goal: self.ep.goal_name.clone(),
            split: self.ep.split.clone(),
            success,
            spl: spl(success, shortest, self.path),
            distance_to_goal: if end.is_finite() { end as f64 } else { shortest },
            steps: self.steps,
            path_length: self.path,
            called_stop: self.called_stop,
            trajectory: t.trajectory,
            actions: t.actions,
            last_probabilities: t.last_probabilities,
            last_prediction_input: t.last_prediction_input,
            map,
            long_term_goals: t.long_term_goals,
        }
    }
}
/// Success weighted by path length (Anderson et al. 2018): `S · ℓ / max(p, ℓ)` for shortest
/// path length `ℓ` and the agent's path length `p`.
pub fn spl(success: bool, shortest: f64, path: f64) -> f64 {
    if success && shortest.is_finite() { shortest / path.max(shortest).max(1e-9) } else { 0.0 }
}

/// The resampling design of episodes: clustered by scene ([`stats::EPISODE_UNIT`]).
fn scene_design(results: &[&NavResult]) -> Design {
    Design::nested(&results.iter().map(|r| vec![r.scene.as_str()]).collect::<Vec<_>>())
}

/// Mean Success, SPL and distance to goal of a set of results, each with its 95 % bootstrap
/// interval over scenes and their episodes ([`super::stats`]), and — for a policy other than FBE — the paired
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
    /// `mean SPL / mean SPL of FBE`, pairs resampled together; undefined (with the reason)
    /// when FBE's SPL is 0 in every episode.
    pub spl_ratio: Ratio,
}

impl NavSummary {
    pub fn of<'a>(results: impl IntoIterator<Item = &'a NavResult>) -> Self {
        let results: Vec<&NavResult> = results.into_iter().collect();
        let success: Vec<f64> = results.iter().map(|r| r.success as u8 as f64).collect();
        let spl: Vec<f64> = results.iter().map(|r| r.spl).collect();
        let dtg: Vec<f64> = results.iter().map(|r| r.distance_to_goal).collect();
        let design = scene_design(&results);
        let (success_ci, spl_ci, distance_to_goal_ci) =
            (stats::mean_interval(&success, &design, 1), stats::mean_interval(&spl, &design, 2), stats::mean_interval(&dtg, &design, 3));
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
        let design = scene_design(&a);
        let succ = |v: &[&NavResult]| v.iter().map(|r| r.success as u8 as f64).collect::<Vec<_>>();
        let spl = |v: &[&NavResult]| v.iter().map(|r| r.spl).collect::<Vec<_>>();
        self.vs_fbe = Some(PairedNav {
            episodes: a.len(),
            success_diff: stats::paired_difference(&succ(&a), &succ(&b), &design, 4),
            spl_diff: stats::paired_difference(&spl(&a), &spl(&b), &design, 5),
            spl_ratio: stats::ratio_interval(&spl(&a), &spl(&b), &design, 6),
        });
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nav_config_refuses_a_distance_scale_that_is_not_positive_and_finite() {
        assert!(NavConfig::default().validate().is_ok());
        for lambda in [0.0, -1.0, f32::NAN, f32::INFINITY] {
            let err = NavConfig { lambda, ..Default::default() }.validate().unwrap_err().to_string();
            assert!(err.contains("lambda") && err.contains("metres"), "{lambda}: {err}");
        }
    }
}
