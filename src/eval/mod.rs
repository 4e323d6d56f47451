//! `ovexp-eval checkpoints` and `ovexp-eval study`: methods scored on the held-out scenes, for
//! seen and unseen goal categories — offline goal-prediction metrics ([`offline`]) and
//! closed-loop ObjectNav in our simulator ([`nav`]) — every checkpoint of a run beside the
//! baselines (frontier exploration, random goals, the co-occurrence prior, the ground-truth
//! upper bound) and the diagnostics a study names ([`study`]: the room oracles, test-time
//! augmentation, other settings), with long-term goals chosen by Eq. 6 ([`policy`]). One loop
//! over the study's [`study::Method`]s scores them ([`run_eval`]). Outputs: a table,
//! `eval.json`, `eval.csv`, `eval.png` and episode renders ([`report`]). Habitat ObjectNav
//! episode files are read by [`episodes`] and run on HM3DSem scenes by Habitat's rules
//! ([`habitat`]); `ovexp-eval episode` (one episode step by step) is [`episode`].
//!
//! Scenes are streamed: at most one scene per worker thread is in memory ([`crate::io::stream_in_order`]);
//! each is loaded, its episodes drawn (or converted from the file) and every method run on
//! them, then dropped. Results are put back in the order of an evaluation that held every
//! scene, so they do not depend on the number of threads.
//! The closed-loop detector (the oracle, or a noisy one: a study's `settings.detector`) is
//! [`detector`].

pub mod detector;
pub mod episode;
pub mod episodes;
pub mod habitat;
pub mod nav;
pub mod objectnav_file;
pub mod offline;
pub mod openvocab;
pub mod policy;
pub mod prior;
pub mod report;
pub mod rooms;
pub use crate::metrics::stats;
pub mod study;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Condvar, Mutex};

use rayon::prelude::*;
use serde::Serialize;

use crate::scene::{self, LoadOptions};
use crate::store::{Dataset, SceneEntry};
use crate::vocab::Vocabulary;
use crate::{Error, Result};
use nav::{GoalClass, NavConfig, NavEpisode, NavResult, NavSummary, NavWorld};
use policy::{GoalInput, GoalPolicy, Predictor};
use report::Row;
use study::{Method, MethodName, Settings};

/// An evaluation (`ovexp-eval checkpoints`, `ovexp-eval study`): what to score, on what, how.
#[derive(Debug, Clone)]
pub struct EvalJob {
    /// Run folders (`ovexp-train fit --out`) or checkpoint files; they name the dataset and the
    /// AP window even when `methods` scores no checkpoint.
    pub runs: Vec<PathBuf>,
    /// Dataset whose held-out scenes are used (default: the one the first run trained on).
    pub data: Option<PathBuf>,
    /// Closed-loop episodes per goal split, spread evenly over the held-out scenes.
    pub episodes: usize,
    /// Offline cases per goal split.
    pub offline_cases: usize,
    /// Scene split to evaluate on (`val`).
    pub split: String,
    /// The methods scored after FBE, in table order ([`study::DEFAULT_METHODS`] for
    /// `ovexp-eval checkpoints`). FBE always comes first: every comparison is paired with it.
    pub methods: Vec<MethodName>,
    /// The settings every method runs with (the paper's by default).
    pub settings: Settings,
    pub out: PathBuf,
    pub seed: u64,
    /// Episode renders to write for the last checkpoint.
    pub renders: usize,
    /// A progress bar (episodes of every method) and a line as each method is done.
    pub progress: bool,
    /// Closed-loop episodes from a Habitat ObjectNav file (`<split>.json.gz`) on the HM3DSem
    /// scenes under a folder, by Habitat's rules, instead of seeded episodes on the dataset's
    /// held-out scenes. No dataset is needed then (the checkpoint's config gives the map
    /// settings); offline metrics, which read stored maps, are not computed for such a run.
    pub habitat: Option<habitat::HabitatJob>,
    /// The weights of the checkpoints' text encoder, to embed goal names outside their
    /// embedding table (HM3D-OVON's open-vocabulary goals).
    pub encoder_weights: Option<PathBuf>,
}

impl EvalJob {
    /// `ovexp-eval checkpoints`: the default methods with the paper's settings, on the runs'
    /// own dataset, [`study::EPISODES`] episodes and [`study::OFFLINE_CASES`] cases per goal
    /// split, written into the first run folder.
    pub fn checkpoints(runs: Vec<PathBuf>) -> EvalJob {
        let out = default_out(&runs);
        EvalJob {
            runs,
            data: None,
            episodes: study::EPISODES,
            offline_cases: study::OFFLINE_CASES,
            split: "val".into(),
            methods: study::DEFAULT_METHODS.to_vec(),
            settings: Settings::default(),
            out,
            seed: 0,
            renders: study::RENDERS,
            progress: false,
            habitat: None,
            encoder_weights: None,
        }
    }
}

/// Where an evaluation of `runs` writes by default: the first run folder (or the folder of the
/// first checkpoint file).
pub fn default_out(runs: &[PathBuf]) -> PathBuf {
    match runs.first() {
        Some(r) if r.is_dir() => r.clone(),
        Some(r) => r.parent().map(PathBuf::from).unwrap_or_default(),
        None => PathBuf::new(),
    }
}

/// The raw-name features of open-vocabulary test maps ([`openvocab::raw_name_table`]).
#[derive(Debug, Clone, Serialize)]
pub struct RawNames {
    /// Distinct raw names with a feature in the evaluated scenes.
    pub names: usize,
    /// How many of them this run embedded (the rest came from the checkpoint's table, the
    /// shipped raw-name table or the cache).
    pub embedded_now: usize,
    /// The cache of embedded names.
    pub cache: String,
}

/// Everything `eval.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub checkpoints: Vec<String>,
    pub dataset: String,
    /// The dataset's scene split evaluated (`val`, `train`), or `habitat` for a Habitat
    /// episode file's scenes.
    pub split: String,
    /// Whether every evaluated scene is known to be held out from every checkpoint's training
    /// (false when some were trained on, with `--split train`, or when a checkpoint does not
    /// record its scenes).
    pub held_out: bool,
    /// The evaluated scenes that some checkpoint trained on (only with `--split train`).
    pub trained_scenes_evaluated: Vec<String>,
    /// What the evaluation could not check or found different (also printed).
    pub warnings: Vec<String>,
    /// How the intervals were computed.
    pub intervals: Intervals,
    pub scenes: Vec<String>,
    pub skipped_scenes: Vec<String>,
    /// How success was judged ([`nav::SuccessRule`]): ours on our own episodes, Habitat's on
    /// a Habitat episode file's.
    pub success_rule: String,
    /// A Habitat file's episodes drawn to run (`None` for our own episodes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub habitat_sampled: Option<usize>,
    /// Of them, those that did not run, per reason (every reason listed).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<BTreeMap<habitat::SkipReason, usize>>,
    /// And each of them with its reason.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub skipped_episodes: Vec<habitat::Skipped>,
    /// Our shortest paths against the file's `info.geodesic_distance` (Habitat episodes).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub geodesic_check: Option<habitat::GeodesicCheck>,
    pub episodes: Vec<NavEpisode>,
    pub rows: Vec<Row>,
    pub results: Vec<NavResult>,
    pub nav_config: NavConfig,
    /// The closed-loop detector: the oracle (an upper bound) or a noisy one, with its rates.
    pub detector: detector::DetectorReport,
    /// Views each checkpoint query averaged (a study's `settings.tta`; 1 = none).
    pub tta_views: usize,
    /// The maps the checkpoints read at test time, a row each (`settings.test_maps`).
    pub test_maps: Vec<openvocab::TestMaps>,
    /// The modality-gap model of `open-vocabulary-noisy` rows, when there are any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub feature_noise: Option<openvocab::FeatureNoise>,
    /// The raw names the open-vocabulary rows' sensor embedded, when there are any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub raw_names: Option<RawNames>,
    /// Side of the window (map cells, and metres) whose unexplored cells offline AP ranks,
    /// around the agent, the same for every method (a study's `settings.ap_window`).
    pub ap_window_cells: usize,
    pub ap_window_m: f32,
    pub episodes_per_second: f64,
    pub threads: usize,
    /// The evaluation's peak resident memory (MB; `None` where the system does not say).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_rss_mb: Option<f64>,
}

/// The resampling of every interval in `eval.json` ([`stats`]).
#[derive(Debug, Clone, Serialize)]
pub struct Intervals {
    pub level: f64,
    pub resamples: usize,
    /// The unit resampled for closed-loop metrics.
    pub episodes: &'static str,
    /// The unit resampled for offline metrics.
    pub offline_cases: &'static str,
}

impl Default for Intervals {
    fn default() -> Self {
        Intervals { level: stats::LEVEL, resamples: stats::RESAMPLES, episodes: stats::EPISODE_UNIT, offline_cases: stats::CASE_UNIT }
    }
}

/// The row name of checkpoint `i`: its file stem (`epoch-003`), or `run/epoch-003` when
/// checkpoints of several runs share a stem.
fn method_name(checkpoints: &[PathBuf], i: usize) -> String {
    let stem = |p: &Path| p.file_stem().and_then(|s| s.to_str()).unwrap_or("model").to_string();
    let mine = stem(&checkpoints[i]);
    if checkpoints.iter().filter(|p| stem(p) == mine).count() < 2 {
        return mine;
    }
    let run = checkpoints[i].parent().and_then(|d| d.file_name()).and_then(|s| s.to_str()).unwrap_or("run");
    format!("{run}/{mine}")
}

/// Checkpoint files of a run folder (`epoch-*.safetensors` by epoch), or the file itself.
pub fn find_checkpoints(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let rd = std::fs::read_dir(path).map_err(|e| Error::io(path, e))?;
    let mut v: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("epoch-") && n.ends_with(".safetensors")))
        .collect();
    v.sort();
    if v.is_empty() {
        return Err(Error::format(path, "no epoch-*.safetensors checkpoints here; point at a run folder written by `ovexp-train fit`"));
    }
    Ok(v)
}

/// The goal classes of the seen (ObjectNav, training categories) and unseen (never in a
/// training map) goal splits: `(split, [(class, name)])`. Seen goals must be among `cats`, the
/// categories (channel order) of the dataset or the checkpoints.
pub fn goal_splits(cats: &[String], vocab: &Vocabulary) -> Result<Vec<(String, Vec<(GoalClass, String)>)>> {
    let mut out = Vec::new();
    for (name, split) in [("seen", "objectnav6"), ("unseen", "unseen")] {
        let goals = vocab
            .split(split)?
            .iter()
            .filter_map(|n| match vocab.find(n)?.0 {
                crate::vocab::Label::Category(_) => cats.iter().position(|c| c == n).map(|k| (GoalClass::Category(k as u16), n.clone())),
                crate::vocab::Label::Unseen(u) => Some((GoalClass::Unseen(u), n.clone())),
                _ => None,
            })
            .collect();
        out.push((name.to_string(), goals));
    }
    Ok(out)
}

/// The checkpoints of `job.runs`, loaded, with the dataset they are evaluated on (`None` for
/// Habitat episodes without `--data`): every checkpoint's vocabulary checked against the
/// dataset's (or the first checkpoint's and `vocab`'s) before any episode runs.
fn open_checkpoints(job: &EvalJob, vocab: &Vocabulary) -> Result<(Vec<PathBuf>, Vec<Predictor>, Option<Dataset>, Vec<policy::CheckpointInfo>)> {
    let mut checkpoints = Vec::new();
    for r in &job.runs {
        checkpoints.extend(find_checkpoints(r)?);
    }
    if checkpoints.is_empty() {
        return Err(Error::Config("no run folders given: ovexp-eval checkpoints RUN_DIR ... (or runs = [...] in a study)".into()));
    }
    let first = Predictor::load(&checkpoints[0])?.with_views(job.settings.tta);
    let data = match (&job.data, &first.data_dir, &job.habitat) {
        (Some(d), _, _) => Some(d.clone()),
        // Habitat episodes need no dataset: the checkpoint's config gives the map settings
        (None, _, Some(_)) => None,
        (None, Some(d), None) => Some(d.clone()),
        (None, None, None) => return Err(Error::format(checkpoints[0].with_file_name("config.json"), "no train.data.dir; pass --data")),
    };
    let ds = data.map(|d| Dataset::open(&d)).transpose()?;
    let mut infos: Vec<policy::CheckpointInfo> = Vec::new();
    for path in &checkpoints {
        let info = policy::checkpoint_info(path)?;
        let (theirs, whose) = match (&ds, infos.first()) {
            (Some(ds), _) => (&ds.manifest.vocab.categories, format!("the dataset's ({})", ds.root.join("manifest.json").display())),
            (None, Some(first)) => (&first.categories, format!("the first checkpoint's ({})", first.config_path.display())),
            (None, None) => (&info.categories, String::new()),
        };
        if &info.categories != theirs {
            return Err(Error::format(
                &info.config_path,
                format!("its vocabulary differs from {whose}: the checkpoint was trained on other categories; evaluate it on its own dataset or pass the matching --data"),
            ));
        }
        infos.push(info);
    }
    if ds.is_none() && !vocab.categories().iter().map(|c| &c.name).eq(infos[0].categories.iter()) {
        return Err(Error::format(
            &infos[0].config_path,
            format!("the checkpoint was trained on categories other than vocabulary {}'s: pass --vocab with the vocabulary its dataset was generated with", vocab.name()),
        ));
    }
    let mut predictors = vec![first];
    for path in &checkpoints[1..] {
        predictors.push(Predictor::load(path)?.with_views(job.settings.tta));
    }
    Ok((checkpoints, predictors, ds, infos))
}

/// The generation config the dataset's maps were made with (its manifest's `config`).
pub fn generation_config(ds: &Dataset) -> Result<crate::store::GenerateConfig> {
    serde_json::from_value(ds.manifest.config.clone())
        .map_err(|e| Error::format(ds.root.join("manifest.json"), format!("`config` is not a generation config this build reads ({e}); regenerate the dataset with this version")))
}

/// The closed-loop settings for maps made with `generation`: its agent, camera, map and explorer
/// (the maps the agent builds are then the maps the checkpoints trained on), with the evaluation's
/// own settings from `eval` (steps, success rule, λ, the long-term goal interval).
pub fn nav_for_dataset(eval: &NavConfig, generation: &crate::store::GenerateConfig) -> NavConfig {
    let explore = crate::plan::ExploreConfig { goal_every: eval.explore.goal_every, ..generation.explore };
    NavConfig { agent: generation.agent, camera: generation.camera, map: generation.map, explore, ..eval.clone() }
}

/// Checks that every checkpoint can run on maps made with `generation` (dataset `manifest`): its
/// window fits the map, and it trained on maps of the same cell size. Other differences of the
/// map-making settings (camera, agent, mapping thresholds) are returned as warnings.
fn check_geometry(checkpoints: &[PathBuf], infos: &[policy::CheckpointInfo], generation: &crate::store::GenerateConfig, manifest: &Path) -> Result<Vec<String>> {
    let mut warnings = Vec::new();
    let map = &generation.map;
    for (path, info) in checkpoints.iter().zip(infos) {
        if info.window > map.size {
            return Err(Error::format(
                &info.config_path,
                format!(
                    "checkpoint {} reads a window of {} map cells (model.crop × model.input_stride), but the maps of {} are {} cells wide: evaluate on a dataset generated with --map-size ≥ {} or train with a smaller crop",
                    path.display(),
                    info.window,
                    manifest.display(),
                    map.size,
                    info.window
                ),
            ));
        }
        let Some(trained) = &info.data_generation else {
            warnings.push(format!(
                "{}: no data_generation recorded (a run of an older ovexp); its maps' settings are not checked against {}",
                info.config_path.display(),
                manifest.display()
            ));
            continue;
        };
        if trained.map.cell != map.cell {
            return Err(Error::format(
                &info.config_path,
                format!(
                    "checkpoint {} trained on maps of {} m cells, but the maps of {} have {} m cells: the model's spatial scale would be wrong; evaluate on a dataset made with the same map.cell",
                    path.display(),
                    trained.map.cell,
                    manifest.display(),
                    map.cell
                ),
            ));
        }
        let differs = |what: &str, a: String, b: String| {
            (a != b).then(|| format!("{}: trained on maps with {what} {a}, evaluated with {b} ({})", info.config_path.display(), manifest.display()))
        };
        let mut trained_map = trained.map;
        trained_map.size = map.size; // the map's extent is free: the window is checked above
        warnings.extend(differs("camera", format!("{:?}", trained.camera), format!("{:?}", generation.camera)));
        warnings.extend(differs("agent", format!("{:?}", trained.agent), format!("{:?}", generation.agent)));
        warnings.extend(differs("mapping", format!("{trained_map:?}"), format!("{map:?}")));
        warnings.extend(differs("explorer", format!("{:?}", trained.explore), format!("{:?}", generation.explore)));
    }
    Ok(warnings)
}

/// Whether scene ids `a` and `b` name the same scene: equal, or one is the other behind an
/// HM3D folder number (`00800-TEEsavR23oF` is `TEEsavR23oF`).
fn same_scene(a: &str, b: &str) -> bool {
    let numbered =
        |long: &str, short: &str| long.len() == short.len() + 6 && long.ends_with(short) && long.as_bytes()[5] == b'-' && long.as_bytes()[..5].iter().all(u8::is_ascii_digit);
    a == b || numbered(a, b) || numbered(b, a)
}

/// The evaluated scenes each checkpoint trained on. Any is an error unless `allow` (an explicit
/// `--split train`), naming the checkpoint and the scenes; checkpoints that do not record their
/// scenes are named in the second value.
fn check_held_out(checkpoints: &[PathBuf], infos: &[policy::CheckpointInfo], evaluated: &[String], allow: bool, what: &str) -> Result<(Vec<String>, Vec<String>)> {
    let mut trained_on = std::collections::BTreeSet::new();
    let mut unchecked = Vec::new();
    for (path, info) in checkpoints.iter().zip(infos) {
        let Some(train) = &info.train_scenes else {
            unchecked.push(path.display().to_string());
            continue;
        };
        let overlap: Vec<&String> = evaluated.iter().filter(|e| train.iter().any(|t| same_scene(t, e))).collect();
        if !overlap.is_empty() && !allow {
            let shown: Vec<&str> = overlap.iter().take(5).map(|s| s.as_str()).collect();
            return Err(Error::format(
                &info.config_path,
                format!(
                    "checkpoint {} trained on {} of the {} scenes to evaluate ({what}): {}{}; they are not held out. Evaluate on scenes it did not train on (--split val, or another --data), or pass --split train to score training scenes on purpose (labelled as such)",
                    path.display(),
                    overlap.len(),
                    evaluated.len(),
                    shown.join(", "),
                    if overlap.len() > shown.len() { ", …" } else { "" }
                ),
            ));
        }
        trained_on.extend(overlap.into_iter().cloned());
    }
    Ok((trained_on.into_iter().collect(), unchecked))
}

/// The AP window in map cells: `metres` over the map's `cell` size, else `largest` (the
/// largest checkpoint window); never more than the map's `size`.
fn ap_window((cell, size): (f32, usize), metres: Option<f32>, largest: usize) -> Result<usize> {
    let cells = match metres {
        None => largest,
        Some(m) if m.is_finite() && m >= cell => (m / cell).round() as usize,
        Some(m) => return Err(Error::Config(format!("settings.ap_window = {m} m: give a side in metres of at least one map cell ({cell} m), e.g. 4.8"))),
    };
    Ok(cells.min(size))
}

/// One scene of the evaluation, in order: a scene of the dataset's split, or a Habitat
/// scene with the (file) indices of its episodes to run.
enum SceneTask<'a> {
    Dataset(&'a SceneEntry),
    Habitat { id: String, source: scene::SceneSource, episodes: Vec<usize> },
}

impl SceneTask<'_> {
    fn id(&self) -> &str {
        match self {
            SceneTask::Dataset(e) => &e.id,
            SceneTask::Habitat { id, .. } => id,
        }
    }

    /// The file indices of a Habitat scene's episodes to run (none for a dataset scene).
    fn habitat_episodes(&self) -> &[usize] {
        match self {
            SceneTask::Dataset(_) => &[],
            SceneTask::Habitat { episodes, .. } => episodes,
        }
    }
}

/// Where an episode goes in the evaluation's episode order — the order of an evaluation that
/// held every scene: seeded episodes by goal split, then scene, storey and draw; Habitat ones
/// by their place in the file.
type EpisodeKey = (usize, usize, usize, usize);

/// What one scene gives the evaluation.
#[derive(Default)]
struct SceneOutcome {
    /// The scene's id when it loaded.
    loaded: Option<String>,
    /// Why the scene was left out (it did not load).
    skipped_scene: Option<String>,
    /// Habitat episodes of the scene that did not run.
    skipped: Vec<habitat::Skipped>,
    house: Option<(String, rooms::House)>,
    truth: Vec<offline::EpisodeTruth>,
    /// The scene's episodes in its own order, with their places in the evaluation's.
    episodes: Vec<(EpisodeKey, NavEpisode)>,
    /// Per method (the evaluation's order), the results of `episodes`, in the same order.
    results: Vec<Vec<NavResult>>,
    /// Goal positions of the episodes whose maps are kept for rendering.
    goal_points: HashMap<EpisodeKey, Vec<(f32, f32)>>,
}

/// The seeded episodes' shares: how many of each goal split the scenes before scene `i`
/// took, passed on from scene to scene (the scenes run in parallel, but a scene's share of
/// `job.episodes` depends on what the scenes before it drew, as in a serial run).
struct Shares {
    taken: Mutex<Vec<Option<Vec<usize>>>>,
    ready: Condvar,
    splits: usize,
}

impl Shares {
    fn new(scenes: usize, splits: usize) -> Self {
        Shares { taken: Mutex::new(vec![None; scenes]), ready: Condvar::new(), splits }
    }

    /// What the scenes before scene `i` took, waiting for scene `i − 1` to pass it on.
    fn before(&self, i: usize) -> Vec<usize> {
        if i == 0 {
            return vec![0; self.splits];
        }
        let mut t = self.taken.lock().expect("shares lock");
        loop {
            if let Some(v) = &t[i - 1] {
                return v.clone();
            }
            t = self.ready.wait(t).expect("shares lock");
        }
    }

    /// Scene `i` passes on what the scenes up to it took.
    fn pass_on(&self, i: usize, taken: Vec<usize>) {
        self.taken.lock().expect("shares lock")[i] = Some(taken);
        self.ready.notify_all();
    }
}

/// Passes on scene `i`'s shares when dropped, so that a scene that fails (or panics) never
/// leaves the next waiting: what it took, or nothing beyond what the scenes before it took.
struct ShareTurn<'a> {
    shares: &'a Shares,
    i: usize,
    passed: bool,
}

impl ShareTurn<'_> {
    fn pass_on(&mut self, taken: Vec<usize>) {
        self.shares.pass_on(self.i, taken);
        self.passed = true;
    }
}

impl Drop for ShareTurn<'_> {
    fn drop(&mut self) {
        if !self.passed {
            let before = self.shares.before(self.i);
            self.shares.pass_on(self.i, before);
        }
    }
}

/// Navigation worlds that get seeded episodes in the dataset's scene `entry`: one per storey
/// with room for episodes (a scene without storeys: one), as the factory shared its episodes.
fn worlds_with_episodes(entry: &SceneEntry) -> usize {
    if entry.storeys.is_empty() { 1 } else { entry.storeys.iter().filter(|s| crate::sim::storey_gets_episodes(s.navigable_m2, entry.storeys.len())).count() }
}

/// Runs the evaluation and writes its outputs into `job.out`: FBE first (every other method is
/// compared with it on the same episodes and cases), then each of `job.methods` in order.
pub fn run_eval(job: &EvalJob, vocab: &Vocabulary) -> Result<EvalReport> {
    job.settings.validate().map_err(Error::Config)?;
    let eval_nav = job.settings.nav();
    eval_nav.validate()?;
    let detector = detector::Detector::new(job.settings.detector, vocab)?;
    let (checkpoints, mut predictors, ds, infos) = open_checkpoints(job, vocab)?;
    let mut methods = Method::list(&job.methods, checkpoints.len(), &job.settings.test_maps);
    // the maps' settings: the dataset's, or (Habitat episodes without one) the checkpoint's
    let (generation, reference) = match &ds {
        Some(ds) => (generation_config(ds)?, ds.root.join("manifest.json")),
        None => {
            let info = &infos[0];
            let generation = info.data_generation.clone().ok_or_else(|| {
                Error::format(&info.config_path, "records no data_generation (a run of an older ovexp): pass --data with the dataset it trained on, whose manifest gives the map settings")
            })?;
            (generation, info.config_path.clone())
        }
    };
    let mut warnings = check_geometry(&checkpoints, &infos, &generation, &reference)?;
    // the agent builds its map the way the checkpoints' maps were made
    let mut nav = nav_for_dataset(&eval_nav, &generation);
    let geometry = (generation.map.cell, generation.map.size);
    let largest = infos.iter().map(|i| i.window).max().unwrap_or(0);
    let window = ap_window(geometry, job.settings.ap_window, largest)?;
    let categories: &[String] = match &ds {
        Some(ds) => {
            ds.require_vocabulary(vocab)?;
            &ds.manifest.vocab.categories
        }
        None => &infos[0].categories,
    };
    let splits = goal_splits(categories, vocab)?;
    // the scenes, in order (nothing loaded yet)
    let (tasks, set, sampled, mut skipped_episodes) = scene_tasks(job, ds.as_ref())?;
    // the Habitat episodes drawn whose scene is there, in file order
    let mut drawn: Vec<usize> = tasks.iter().flat_map(SceneTask::habitat_episodes).copied().collect();
    drawn.sort_unstable();
    // open-vocabulary goals: embedded with the checkpoints' encoder, found by raw name
    let named = match &set {
        Some(set) if set.ovon => habitat::NamedGoals::of(set, drawn.iter().copied(), vocab),
        _ => habitat::NamedGoals::default(),
    };
    if !named.0.is_empty() {
        for p in predictors.iter_mut() {
            p.embed_goal_names(&named.0, job.encoder_weights.as_deref())?;
        }
        let before = methods.len();
        methods.retain(|m| !matches!(m, Method::Cooccurrence | Method::RoomOracle(_)));
        if methods.len() < before {
            warnings.push(format!(
                "{} goal names are outside vocabulary {} (e.g. {:?}): the co-occurrence prior and the room oracles, which have room statistics only for its names, are left out",
                named.0.len(),
                vocab.name(),
                named.0[0]
            ));
        }
    }
    if set.as_ref().is_some_and(|s| s.ovon) {
        nav.habitat_rule = nav::SuccessRule::ViewPoints { distance: episodes::OVON_SUCCESS_DISTANCE };
    }
    nav.validate()?;
    let nav = &nav;
    let rooms_needed = methods.iter().any(|m| m.needs_rooms());
    if let (Some(h), Some(ds)) = (&job.habitat, &ds) {
        warnings.push(format!(
            "offline metrics need the stored maps of scenes that are evaluated, and {} evaluates the scenes of {}, not those of {}: run `ovexp-eval checkpoints` without --habitat-episodes for them",
            "this run",
            h.file.display(),
            ds.root.display()
        ));
    }
    if job.habitat.is_some() {
        let differs = habitat::agent_differences(nav);
        if !differs.is_empty() {
            warnings.push(format!("the agent differs from habitat-lab's ObjectNav agent (the checkpoints' maps were made with it): {}", differs.join(", ")));
        }
    }
    let evaluated: Vec<String> = tasks.iter().map(|t| t.id().to_string()).collect();
    let what = match (&job.habitat, &ds) {
        (Some(_), _) => "the Habitat episode file's scenes".to_string(),
        (None, Some(ds)) => format!("split {:?} of {}", job.split, ds.root.join("manifest.json").display()),
        (None, None) => unreachable!("open_checkpoints opens a dataset unless Habitat episodes are given"),
    };
    let on_purpose = job.split == "train";
    let (trained_scenes_evaluated, unchecked) = check_held_out(&checkpoints, &infos, &evaluated, on_purpose, &what)?;
    if !unchecked.is_empty() {
        warnings.push(format!(
            "{} checkpoints record no train_scenes (runs of an older ovexp): whether the evaluated scenes are held out is not checked ({})",
            unchecked.len(),
            unchecked.join(", ")
        ));
    }
    if !trained_scenes_evaluated.is_empty() {
        warnings.push(format!("NOT HELD OUT: the checkpoints trained on {} of the {} evaluated scenes (--split train)", trained_scenes_evaluated.len(), evaluated.len()));
    }
    for w in &warnings {
        eprintln!("eval: warning: {w}");
    }
    std::fs::create_dir_all(&job.out).map_err(|e| Error::io(&job.out, e))?;
    let (open_vocab, raw_names) = open_vocabulary_models(job, &methods, &predictors, &tasks, ds.as_ref(), vocab)?;
    let door_stats = if rooms_needed { rooms::DoorStats::from_generator(rooms::DOOR_STATS_HOUSES, rooms::DOOR_STATS_SEED) } else { Default::default() };
    let prior = prior::CooccurrencePrior::from_room_stats(vocab, categories, Default::default());
    let planned = match &set {
        Some(_) => sampled,
        None => job.episodes * splits.len(),
    };
    let bar = crate::io::StageBar::new(job.progress, "eval", (planned * methods.len()) as u64, "episodes");
    let t0 = std::time::Instant::now();
    let context = MethodContext {
        job,
        nav,
        checkpoints: &checkpoints,
        predictors: &predictors,
        ds: ds.as_ref(),
        window,
        prior: &prior,
        door_stats: &door_stats,
        bar: &bar,
        open_vocab: &open_vocab,
        rendered: last_checkpoint(&methods),
    };
    let per_world = job.episodes.div_ceil(tasks.iter().map(|t| if let SceneTask::Dataset(e) = t { worlds_with_episodes(e) } else { 0 }).sum::<usize>().max(1));
    let shares = Shares::new(tasks.len(), splits.len());
    let habitat_renders = drawn[..drawn.len().min(job.renders)].to_vec();
    let scene_job = SceneJob { context: &context, methods: &methods, vocab, named: &named, habitat_renders, detector: &detector, rooms: rooms_needed, categories: categories.len(), splits: &splits, set: set.as_ref(), per_world, shares: &shares };
    let workers = rayon::current_num_threads();
    // the first scene that fails stops the others from starting (its error is the run's)
    let outcomes = crate::io::try_stream_in_order(&tasks, workers, |i, task| scene_job.run(i, task));
    bar.finish();
    // back into the order of an evaluation that held every scene
    let mut scenes = Vec::new();
    let mut skipped = Vec::new();
    let mut truth = offline::Truth::default();
    let mut houses = HashMap::new();
    let mut keyed: Vec<(EpisodeKey, NavEpisode, Vec<NavResult>)> = Vec::new();
    let mut goal_points = HashMap::new();
    for o in outcomes? {
        scenes.extend(o.loaded);
        skipped.extend(o.skipped_scene);
        skipped_episodes.extend(o.skipped);
        houses.extend(o.house);
        truth.extend(o.truth);
        goal_points.extend(o.goal_points);
        let mut per_method: Vec<std::vec::IntoIter<NavResult>> = o.results.into_iter().map(Vec::into_iter).collect();
        for (key, e) in o.episodes {
            let results = per_method.iter_mut().map(|r| r.next().expect("a result per episode and method")).collect();
            keyed.push((key, e, results));
        }
    }
    if scenes.is_empty() {
        return Err(match (&job.habitat, &ds) {
            (Some(h), _) => Error::format(&h.file, format!("none of its scenes loads from {}: {}", h.scenes.display(), skipped.iter().chain(skipped_episodes.iter().map(|s| &s.detail)).take(5).cloned().collect::<Vec<_>>().join("; "))),
            (None, Some(ds)) => Error::format(
                ds.root.join("manifest.json"),
                format!("no loadable scene in split {:?} to evaluate on (skipped: {}); generate more scenes or pass --split", job.split, skipped.len()),
            ),
            (None, None) => unreachable!("a dataset or Habitat episodes"),
        });
    }
    if let (Some(h), true) = (&job.habitat, keyed.is_empty()) {
        let shown: Vec<String> = skipped_episodes.iter().take(5).map(|s| format!("{} episode {}: {}", s.scene, s.episode_id, s.detail)).collect();
        return Err(Error::format(&h.file, format!("no episode could be converted ({}): {}", habitat::skipped_line(&skipped_episodes, sampled), shown.join("; "))));
    }
    keyed.sort_by_key(|k| k.0);
    skipped_episodes.sort_by(|a, b| (&a.scene, &a.episode_id).cmp(&(&b.scene, &b.episode_id)));
    let episodes: Vec<NavEpisode> = keyed.iter().map(|k| k.1.clone()).collect();
    let mut by_method: Vec<Vec<NavResult>> = vec![Vec::with_capacity(keyed.len()); methods.len()];
    for (_, _, results) in keyed.iter_mut() {
        for (m, r) in std::mem::take(results).into_iter().enumerate() {
            by_method[m].push(r);
        }
    }
    // offline: every method on the same cases, from the stored maps of the scenes evaluated
    let cases = match &ds {
        Some(ds) => offline::cases(ds, &job.split, &splits, &truth, job.offline_cases, job.seed, job.settings.goals_not_in_view)?,
        None => Vec::new(),
    };
    let mut scored = Scored::default();
    let last_checkpoint = context.rendered;
    for (&method, mut res) in methods.iter().zip(by_method) {
        // offline metrics read the stored categorical maps, which hold no instances: an
        // open-vocabulary row has closed-loop results only
        let off = match &ds {
            Some(ds) if !method.reads_feature_maps() => context.score_offline(ds, &cases, &truth, &houses, method)?,
            _ => Vec::new(),
        };
        if Some(method) == last_checkpoint {
            // the first `renders` episodes, in episode order
            for (i, (r, key)) in res.iter_mut().zip(keyed.iter().map(|k| k.0)).enumerate() {
                if r.map.is_none() {
                    continue;
                }
                if i < job.renders {
                    let file = job.out.join(format!("episode-{}-{:03}-{}.png", r.scene, r.episode, r.split));
                    report::render_episode(r, &goal_points[&key], &file)?;
                }
                r.map = None;
            }
        }
        let (name, epoch) = context.name(method);
        if job.progress {
            eprintln!("eval: {name} done ({:.1} s)", t0.elapsed().as_secs_f64());
        }
        scored.add(method, name, epoch, res, off, &splits);
    }
    let Scored { rows, results, n_episodes, .. } = scored;
    let secs = t0.elapsed().as_secs_f64();
    let habitat_run = job.habitat.is_some();
    let report = EvalReport {
        checkpoints: checkpoints.iter().map(|p| p.display().to_string()).collect(),
        dataset: ds.as_ref().map_or(String::new(), |ds| ds.root.display().to_string()),
        split: if habitat_run { "habitat".into() } else { job.split.clone() },
        held_out: trained_scenes_evaluated.is_empty() && unchecked.is_empty(),
        trained_scenes_evaluated,
        warnings,
        intervals: Intervals::default(),
        scenes,
        skipped_scenes: skipped,
        success_rule: if habitat_run { nav.habitat_rule.describe(nav.success_distance) } else { nav::SuccessRule::Ours.describe(nav.success_distance) },
        habitat_sampled: habitat_run.then_some(sampled),
        skipped: habitat_run.then(|| habitat::count_reasons(&skipped_episodes)),
        // a Habitat episode's id is its index in the file
        geodesic_check: set.as_ref().map(|set| habitat::GeodesicCheck::of(episodes.iter().map(|e| (e, set.episodes.get(e.id as usize).and_then(|f| f.geodesic_distance))))),
        skipped_episodes,
        episodes,
        rows,
        results,
        nav_config: nav.clone(),
        detector: detector.report(),
        tta_views: job.settings.tta,
        test_maps: job.settings.test_maps.clone(),
        feature_noise: job.settings.test_maps.contains(&openvocab::TestMaps::OpenVocabularyNoisy).then_some(job.settings.feature_noise),
        raw_names,
        ap_window_cells: window,
        ap_window_m: window as f32 * geometry.0,
        episodes_per_second: n_episodes as f64 / secs.max(1e-9),
        threads: rayon::current_num_threads(),
        peak_rss_mb: crate::io::peak_rss_bytes().map(|b| b as f64 / 1e6),
    };
    crate::io::write_atomic(&job.out.join("eval.json"), &serde_json::to_vec_pretty(&report).expect("serialise"))?;
    crate::io::write_atomic(&job.out.join("eval.csv"), report::csv(&report.rows).as_bytes())?;
    report::plot(&report.rows, &job.out.join("eval.png"))?;
    Ok(report)
}

/// The evaluation's scenes in order, without loading any: the dataset's split (loadable
/// entries), or the Habitat file's scenes found under the scenes folder with the episodes drawn
/// for each. For Habitat episodes also the episode set, how many were drawn and those whose
/// scene is missing.
#[allow(clippy::type_complexity)]
fn scene_tasks<'a>(job: &EvalJob, ds: Option<&'a Dataset>) -> Result<(Vec<SceneTask<'a>>, Option<episodes::EpisodeSet>, usize, Vec<habitat::Skipped>)> {
    let Some(h) = &job.habitat else {
        let ds = ds.expect("a dataset without Habitat episodes");
        let tasks = ds.manifest.scenes.iter().filter(|s| s.split == job.split && s.status == "ok").map(SceneTask::Dataset).collect();
        return Ok((tasks, None, 0, Vec::new()));
    };
    if h.sample == Some(0) {
        return Err(Error::Config(format!("--episodes 0 with --habitat-episodes {} runs nothing: give at least 1, or leave it out for every episode of the file", h.file.display())));
    }
    let set = episodes::EpisodeSet::load(&h.file)?;
    let (sampled, by_scene) = habitat::episodes_by_scene(&set, h.sample, job.seed);
    let sources = scene::source::discover(&h.scenes)?;
    let (mut tasks, mut missing) = (Vec::new(), Vec::new());
    for (id, episodes) in by_scene {
        match sources.iter().find(|s| s.id == id || s.id.ends_with(&format!("-{id}"))) {
            Some(src) => tasks.push(SceneTask::Habitat { id, source: src.clone(), episodes }),
            None => missing.extend(episodes.iter().map(|&i| habitat::Skipped {
                scene: id.clone(),
                episode_id: set.episodes[i].episode_id.clone(),
                reason: habitat::SkipReason::SceneMissing,
                detail: format!("no {id}.semantic.glb under {}", h.scenes.display()),
            })),
        }
    }
    if tasks.is_empty() {
        let ids: Vec<&str> = missing.iter().map(|s| s.scene.as_str()).collect::<std::collections::BTreeSet<_>>().into_iter().take(5).collect();
        return Err(Error::format(&h.file, format!("none of its scenes is under {} (wanted {}): point --scenes at the HM3DSem folder holding them", h.scenes.display(), ids.join(", "))));
    }
    Ok((tasks, Some(set), sampled, missing))
}

/// The method whose episodes are rendered: the last checkpoint on the last of the test maps.
fn last_checkpoint(methods: &[Method]) -> Option<Method> {
    methods.iter().rev().find(|m| matches!(m, Method::Checkpoint(..))).copied()
}

/// The open-vocabulary test maps of every checkpoint method that reads them: the raw names of
/// the evaluated scenes (read from their descriptors, nothing loaded), embedded with each
/// checkpoint's encoder ([`openvocab::raw_name_table`], cached in the output folder), their
/// feature vocabulary folded into the checkpoint.
#[allow(clippy::type_complexity)]
fn open_vocabulary_models(
    job: &EvalJob,
    methods: &[Method],
    predictors: &[Predictor],
    tasks: &[SceneTask],
    ds: Option<&Dataset>,
    vocab: &Vocabulary,
) -> Result<(HashMap<(usize, openvocab::TestMaps), openvocab::OpenVocabModel>, Option<RawNames>)> {
    let wanted: Vec<(usize, openvocab::TestMaps)> = methods.iter().filter_map(|m| match m {
        Method::Checkpoint(ci, t) if t.is_open_vocabulary() => Some((*ci, *t)),
        _ => None,
    }).collect();
    let mut out = HashMap::new();
    if wanted.is_empty() {
        return Ok((out, None));
    }
    // the descriptors of the scenes (a scene whose descriptor is not found is reported, and
    // skipped, when it is loaded)
    let descriptors: Vec<PathBuf> = tasks.iter().filter_map(|t| match t {
        SceneTask::Dataset(entry) => ds.expect("dataset scenes come from a dataset").scene_source(entry).ok().map(|s| s.txt),
        SceneTask::Habitat { source, .. } => Some(source.txt.clone()),
    }).filter(|p| p.is_file()).collect();
    let names = openvocab::raw_names_of(&descriptors, vocab)?;
    let cache = job.out.join(openvocab::RAW_NAME_CACHE);
    let mut tables: HashMap<usize, crate::embed::EmbeddingTable> = HashMap::new();
    let mut embedded = 0;
    for &(ci, t) in &wanted {
        if !tables.contains_key(&ci) {
            let (table, now) = openvocab::raw_name_table(&predictors[ci].table, &names, job.encoder_weights.as_deref(), &cache)?;
            embedded += now;
            tables.insert(ci, table);
        }
        out.insert((ci, t), openvocab::OpenVocabModel::new(&predictors[ci], t, &tables[&ci], job.settings.feature_noise, job.seed)?);
    }
    Ok((out, Some(RawNames { names: names.len(), embedded_now: embedded, cache: cache.display().to_string() })))
}

/// What every scene of an evaluation shares.
struct SceneJob<'a> {
    context: &'a MethodContext<'a>,
    methods: &'a [Method],
    vocab: &'a Vocabulary,
    named: &'a habitat::NamedGoals,
    /// The Habitat episodes (file indices, sorted) whose maps are kept for rendering: the first
    /// `job.renders` drawn, so that the maps kept never grow with the number of scenes.
    habitat_renders: Vec<usize>,
    detector: &'a detector::Detector,
    rooms: bool,
    categories: usize,
    splits: &'a [(String, Vec<(GoalClass, String)>)],
    set: Option<&'a episodes::EpisodeSet>,
    /// Seeded episodes per world and goal split.
    per_world: usize,
    shares: &'a Shares,
}

impl SceneJob<'_> {
    /// Scene `i` of the evaluation: loaded, its worlds built and episodes drawn or converted,
    /// every method run on them; the scene is dropped when this returns.
    fn run(&self, i: usize, task: &SceneTask) -> Result<SceneOutcome> {
        let ctx = self.context;
        let (job, nav) = (ctx.job, ctx.nav);
        // a dataset scene's seeded episodes depend on the shares of the scenes before it
        let mut turn = matches!(task, SceneTask::Dataset(_)).then_some(ShareTurn { shares: self.shares, i, passed: false });
        let mut out = SceneOutcome::default();
        let (id, loaded) = match task {
            SceneTask::Dataset(entry) => {
                let ds = ctx.ds.expect("dataset scenes come from a dataset");
                let loaded = ds.load_scene(entry, self.vocab).and_then(|(src, sc)| {
                    let layout = match src.glb.parent() {
                        Some(dir) if self.rooms => rooms::read_room_layout(dir)?,
                        _ => None,
                    };
                    Ok((sc, layout))
                });
                (entry.id.clone(), loaded)
            }
            SceneTask::Habitat { id, source, .. } => (id.clone(), scene::load(source, self.vocab, &LoadOptions::default()).map(|sc| (sc, None))),
        };
        let (sc, layout) = match loaded {
            Ok(v) => v,
            Err(e) => {
                match task {
                    SceneTask::Dataset(_) => {
                        eprintln!("eval: skipping scene {id}: {e}");
                        out.skipped_scene = Some(format!("{id}: {e}"));
                    }
                    SceneTask::Habitat { episodes, .. } => {
                        let set = self.set.expect("Habitat scenes come with their episode set");
                        out.skipped.extend(episodes.iter().map(|&k| habitat::Skipped {
                            scene: id.clone(),
                            episode_id: set.episodes[k].episode_id.clone(),
                            reason: habitat::SkipReason::SceneUnreadable,
                            detail: e.to_string(),
                        }));
                    }
                }
                return Ok(out);
            }
        };
        if self.rooms {
            let Some(layout) = layout else {
                return Err(Error::Config(format!(
                    "methods room_oracle_*: scene {id} has no <id>.layout.json (room types); the room oracles need procedural houses (ovexp-data synth / generate): leave them out of the study's methods for other scenes"
                )));
            };
            out.house = Some((id.clone(), rooms::House::new(&sc, layout)));
        }
        if let (Some(ds), SceneTask::Dataset(_), true) = (ctx.ds, task, job.offline_cases > 0) {
            out.truth = offline::Truth::of_scene(ds, &job.split, &id, &sc, &nav.map)?;
        }
        // the scene's worlds and episodes: (world, key, episode, keep its map for rendering)
        let mut worlds: Vec<NavWorld> = Vec::new();
        let mut eps: Vec<(usize, EpisodeKey, NavEpisode, bool)> = Vec::new();
        let renders = if ctx.rendered.is_some() { job.renders } else { 0 };
        match task {
            SceneTask::Dataset(entry) => {
                // one world per storey with room for episodes (a scene without storeys: its bottom)
                if sc.storeys.is_empty() {
                    worlds.push(NavWorld::new(&id, &sc, self.categories, nav).with_detector(self.detector.clone()));
                }
                for st in &sc.storeys {
                    let w = NavWorld::on_storey(&id, &sc, self.categories, nav, st).with_detector(self.detector.clone());
                    if crate::sim::storey_gets_episodes(w.nav.area(), sc.storeys.len()) {
                        worlds.push(w);
                    }
                }
                if worlds.len() != worlds_with_episodes(entry) {
                    let ds = ctx.ds.expect("dataset scenes come from a dataset");
                    return Err(Error::format(
                        ds.root.join("manifest.json"),
                        format!("scene {id}: the manifest records {} storeys with room for episodes, the scene has {} now: was it changed after generation? regenerate the dataset", worlds_with_episodes(entry), worlds.len()),
                    ));
                }
                // every world draws its full share, then takes what the scenes before it left
                let mut drawn: Vec<Vec<Vec<NavEpisode>>> = Vec::new();
                for w in worlds.iter_mut() {
                    let mut per_split = Vec::new();
                    for (name, classes) in self.splits {
                        let goals: Vec<(GoalClass, String, String)> = classes.iter().map(|(k, n)| (*k, n.clone(), name.clone())).collect();
                        per_split.push(w.episodes(&goals, self.per_world, job.seed ^ name.len() as u64, nav));
                    }
                    drawn.push(per_split);
                }
                let mut taken = self.shares.before(i);
                // episode numbers run on over the storeys of a scene
                let mut ids = vec![0u32; self.splits.len()];
                for (wi, (w, per_split)) in worlds.iter_mut().zip(drawn).enumerate() {
                    for (si, split_eps) in per_split.into_iter().enumerate() {
                        let left = job.episodes.saturating_sub(taken[si]);
                        for (k, mut e) in split_eps.into_iter().take(left).enumerate() {
                            e.id = ids[si];
                            ids[si] += 1;
                            w.distance_to_success(e.goal, nav);
                            // a split's first episodes (the final order puts earlier splits first)
                            let keep = taken[si] < renders;
                            eps.push((wi, (si, i, wi, k), e, keep));
                            taken[si] += 1;
                        }
                    }
                }
                turn.as_mut().expect("a dataset scene's turn").pass_on(taken);
            }
            SceneTask::Habitat { episodes, .. } => {
                let set = self.set.expect("Habitat scenes come with their episode set");
                let mut keys: Vec<Option<usize>> = Vec::new();
                for &k in episodes {
                    let e = &set.episodes[k];
                    // the storey whose floor is nearest to the start
                    let storey = sc.storey_nearest(e.start_height).map(|s| s.index);
                    let wi = match keys.iter().position(|&s| s == storey) {
                        Some(wi) => wi,
                        None => {
                            keys.push(storey);
                            let w = match storey {
                                Some(st) => NavWorld::on_storey(&id, &sc, self.categories, nav, &sc.storeys[st]),
                                None => NavWorld::new(&id, &sc, self.categories, nav),
                            };
                            worlds.push(w.with_detector(self.detector.clone()));
                            worlds.len() - 1
                        }
                    };
                    match habitat::convert_episode(&mut worlds[wi], e, &std::iter::once(&e.category).chain(&e.children).filter_map(|c| set.goals_of(&e.scene, c)).collect::<Vec<_>>(), k as u32, self.vocab, self.named, nav) {
                        Ok(ep) => {
                            let keep = self.habitat_renders.binary_search(&k).is_ok();
                            eps.push((wi, (0, k, 0, 0), ep, keep));
                        }
                        Err((reason, detail)) => out.skipped.push(habitat::Skipped { scene: id.clone(), episode_id: e.episode_id.clone(), reason, detail }),
                    }
                }
            }
        }
        for m in self.methods {
            out.results.push(ctx.run_nav(*m, &worlds, &eps, out.house.as_ref().map(|h| &h.1))?);
        }
        for (wi, key, e, keep) in &eps {
            if *keep {
                out.goal_points.insert(*key, worlds[*wi].goal_points(e.goal));
            }
        }
        if job.progress {
            ctx.bar.println(&format!("eval: scene {id}: {} episodes × {} methods", eps.len(), self.methods.len()));
        }
        out.episodes = eps.into_iter().map(|(_, key, e, _)| (key, e)).collect();
        out.loaded = Some(id);
        Ok(out)
    }
}

/// What the methods are scored with: the checkpoints, the prior and the room statistics.
struct MethodContext<'a> {
    job: &'a EvalJob,
    nav: &'a NavConfig,
    checkpoints: &'a [PathBuf],
    predictors: &'a [Predictor],
    ds: Option<&'a Dataset>,
    window: usize,
    prior: &'a prior::CooccurrencePrior,
    door_stats: &'a rooms::DoorStats,
    bar: &'a crate::io::StageBar,
    /// Each checkpoint's open-vocabulary test maps, by checkpoint index and kind.
    open_vocab: &'a HashMap<(usize, openvocab::TestMaps), openvocab::OpenVocabModel>,
    /// The method whose episodes are rendered: the last checkpoint's last row.
    rendered: Option<Method>,
}

impl MethodContext<'_> {
    /// A method's row name and epoch.
    fn name(&self, method: Method) -> (String, Option<usize>) {
        match method {
            Method::Fbe => (GoalPolicy::Frontier.name(), None),
            Method::Random => (GoalPolicy::Random.name(), None),
            Method::Cooccurrence => ("cooccurrence".into(), None),
            Method::GroundTruth => ("ground_truth".into(), None),
            Method::RoomOracle(k) => (k.method_name().into(), None),
            Method::Checkpoint(ci, openvocab::TestMaps::Language) => (method_name(self.checkpoints, ci), self.predictors[ci].epoch),
            Method::Checkpoint(ci, t) => (format!("{} {}", method_name(self.checkpoints, ci), t.name()), self.predictors[ci].epoch),
        }
    }

    /// The closed-loop policy of `method`.
    fn policy(&self, method: Method) -> GoalPolicy<'_> {
        match method {
            Method::Fbe => GoalPolicy::Frontier,
            Method::Random => GoalPolicy::Random,
            Method::Cooccurrence => GoalPolicy::Prior(self.prior),
            // Eq. 6 on the goal's true cells: the most a prediction can gain in closed loop
            Method::GroundTruth => GoalPolicy::Oracle,
            Method::RoomOracle(k) => GoalPolicy::Rooms(k),
            Method::Checkpoint(ci, openvocab::TestMaps::Language) => GoalPolicy::Model(&self.predictors[ci]),
            Method::Checkpoint(ci, t) => GoalPolicy::OpenVocab(&self.predictors[ci], &self.open_vocab[&(ci, t)]),
        }
    }

    /// Runs `method` on a scene's episodes (on its `worlds`; `house`: its rooms), in parallel;
    /// the maps of episodes marked `keep` are kept (for the last checkpoint's renders).
    fn run_nav(&self, method: Method, worlds: &[NavWorld], eps: &[(usize, EpisodeKey, NavEpisode, bool)], house: Option<&rooms::House>) -> Result<Vec<NavResult>> {
        let policy = self.policy(method);
        let (name, _) = self.name(method);
        let renders = Some(method) == self.rendered;
        let goal_of = |w: &NavWorld, e: &NavEpisode| -> Result<GoalInput> {
            match method {
                Method::Fbe | Method::Random => Ok(GoalInput::None),
                Method::GroundTruth => Ok(GoalInput::TrueCells(w.oracle_goal(e.goal))),
                Method::RoomOracle(k) => {
                    let house = house.ok_or_else(|| Error::Runtime(format!("room oracle without the rooms of scene {}", w.id)))?;
                    Ok(GoalInput::Rooms(rooms::goal_input(self.prior, self.door_stats, &e.goal_name, house, k)?))
                }
                Method::Cooccurrence | Method::Checkpoint(..) => policy.goal_input(&e.goal_name),
            }
        };
        eps.par_iter()
            .map(|(wi, _, e, keep)| {
                let w = &worlds[*wi];
                let mut r = nav::run_episode(w, e, &policy, &goal_of(w, e)?, self.nav, self.job.seed, renders && *keep)?;
                // each episode names its row, so checkpoints of several runs that share a stem stay apart
                if let Method::Checkpoint(..) = method {
                    r.policy = name.clone();
                }
                self.bar.inc(1, || name.clone());
                Ok(r)
            })
            .collect()
    }

    /// Scores `method` offline on `cases` of the stored maps.
    fn score_offline(&self, ds: &Dataset, cases: &[offline::OfflineCase], truth: &offline::Truth, houses: &HashMap<String, rooms::House>, method: Method) -> Result<Vec<offline::CaseScore>> {
        let m = match method {
            Method::GroundTruth => offline::Method::GroundTruth,
            Method::RoomOracle(knowledge) => offline::Method::Rooms { prior: self.prior, doors: self.door_stats, houses, knowledge },
            _ => offline::Method::Policy(self.policy(method)),
        };
        offline::evaluate(ds, cases, truth, &m, self.job.seed, self.window, self.nav.lambda)
    }
}

/// The rows and episode results of the methods scored so far, FBE's kept to pair the others with.
#[derive(Default)]
struct Scored {
    rows: Vec<Row>,
    results: Vec<NavResult>,
    n_episodes: usize,
    /// FBE's closed-loop results and offline scores.
    fbe: Option<(Vec<NavResult>, Vec<offline::CaseScore>)>,
}

impl Scored {
    /// Adds a method's rows (one per goal split; paired with FBE unless it is FBE) and results.
    fn add(&mut self, method: Method, name: String, epoch: Option<usize>, res: Vec<NavResult>, scores: Vec<offline::CaseScore>, splits: &[(String, Vec<(GoalClass, String)>)]) {
        self.n_episodes += res.len();
        let fbe = self.fbe.as_ref().filter(|_| method != Method::Fbe);
        let off = offline::summarise(&scores, fbe.map(|f| f.1.as_slice()));
        for (split, _) in splits {
            let mine = || res.iter().filter(|r| &r.split == split);
            let mut nav = NavSummary::of(mine());
            if let Some((fbe_nav, _)) = fbe {
                nav = nav.paired_with(mine(), fbe_nav);
            }
            self.rows.push(Row {
                method: name.clone(),
                epoch,
                split: split.clone(),
                nav: (nav.episodes > 0).then_some(nav),
                offline: off.iter().find(|o| &o.0 == split).map(|o| o.1.clone()),
            });
        }
        if method == Method::Fbe {
            self.results.extend(res.iter().cloned());
            self.fbe = Some((res, scores));
        } else {
            self.results.extend(res);
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn scene_ids_match_with_or_without_the_hm3d_folder_number_only() {
        use super::same_scene;
        assert!(same_scene("TEEsavR23oF", "TEEsavR23oF"));
        assert!(same_scene("00800-TEEsavR23oF", "TEEsavR23oF") && same_scene("TEEsavR23oF", "00800-TEEsavR23oF"));
        assert!(!same_scene("house-TEEsavR23oF", "TEEsavR23oF"), "only a five-digit folder number");
        assert!(!same_scene("00800-xTEEsavR23oF", "TEEsavR23oF") && !same_scene("a-b", "b") && !same_scene("TEEsavR23oF", "TEEsavR23oG"));
    }
}
