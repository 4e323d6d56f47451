//! `ovexp-eval episode`: one closed-loop episode rendered step by step for inspection — any
//! policy (a checkpoint, FBE, random), any scene, a goal by category name whose embedding can be
//! replaced by free text through a text encoder or by a vector from a file (image goals,
//! InstanceImageNav-style). Writes `frame-NNNN.png` every few steps, `episode.png`,
//! `trace.jsonl` (pose and action per step), `result.json` and, for a checkpoint,
//! `prediction.safetensors` (its last prediction with the map it read).

use std::path::{Path, PathBuf};

use serde_json::json;

use super::detector::{Detector, DetectorConfig};
use super::nav::{GoalClass, NavConfig, NavEpisode, NavResult, NavWorld, Recording, run_episode_with};
use super::policy::{GoalInput, GoalPolicy, Predictor};
use super::prior::CooccurrencePrior;
use super::report;
use crate::embed::EncoderKind;
use crate::scene::{self, LoadOptions};
use crate::sim::Pose;
use crate::vocab::{Label, Vocabulary};
use crate::{Error, Result};

/// Where the goal embedding given to a checkpoint comes from.
#[derive(Debug, Clone)]
pub enum GoalEmbedding {
    /// The category name through the checkpoint's embedding table.
    Name,
    /// Free text through a text encoder (`weights` = its model folder).
    Text { text: String, encoder: EncoderKind, weights: PathBuf },
    /// A vector from a file: a JSON array, or numbers separated by spaces, commas or newlines.
    File(PathBuf),
}

/// `ovexp-eval episode` options.
#[derive(Debug, Clone)]
pub struct EpisodeJob {
    /// A checkpoint file, or `None` with `baseline` `fbe` / `random`.
    pub checkpoint: Option<PathBuf>,
    pub baseline: String,
    /// A scene: `*.semantic.glb` or a folder holding one.
    pub scene: PathBuf,
    /// The goal category (a training or unseen-split name): what the detector looks for and
    /// success is measured against.
    pub goal: String,
    pub embedding: GoalEmbedding,
    /// Start `(x, z, heading in degrees)`; default: a seeded start as `checkpoints` draws them.
    pub start: Option<(f32, f32, f32)>,
    pub seed: u64,
    /// A frame every this many steps.
    pub every: usize,
    pub nav: NavConfig,
    /// The detector the agent maps and detects its goal with (default the oracle), as
    /// `checkpoints` runs it: the same seed, scene and episode give the same draws.
    pub detector: DetectorConfig,
    pub out: PathBuf,
}

/// Saves the policy's last prediction with what it was asked (`prediction.safetensors`): the
/// map (`obstacle`, `explored` `[M, M]` U8; categories as COO `semantic_cells` U32,
/// `semantic_categories` U16, `semantic_values` U8), `probabilities` `[M, M]` F32, and metadata
/// `center_cell` (the map cell the model's window was centred on), `policy`, `goal`. The Python
/// package's tests check its `Predictor.predict` against it.
fn write_prediction(path: &Path, map: &crate::mapping::CategoricalMap, center: usize, prob: &[f32], policy: &str, goal: &str) -> Result<()> {
    use safetensors::Dtype;
    let m = map.frame.size;
    let sem = map.semantic_sorted();
    let cells: Vec<u8> = sem.iter().flat_map(|s| s.0.to_le_bytes()).collect();
    let cats: Vec<u8> = sem.iter().flat_map(|s| s.1.to_le_bytes()).collect();
    let vals: Vec<u8> = sem.iter().map(|s| s.2).collect();
    let probs: Vec<u8> = prob.iter().flat_map(|v| v.to_le_bytes()).collect();
    let tensors = [
        ("obstacle", Dtype::U8, vec![m, m], map.obstacle.as_slice()),
        ("explored", Dtype::U8, vec![m, m], map.explored.as_slice()),
        ("semantic_cells", Dtype::U32, vec![sem.len()], &cells),
        ("semantic_categories", Dtype::U16, vec![sem.len()], &cats),
        ("semantic_values", Dtype::U8, vec![sem.len()], &vals),
        ("probabilities", Dtype::F32, vec![m, m], &probs),
    ];
    let meta: std::collections::HashMap<String, String> = [
        ("center_cell", center.to_string()),
        ("policy", policy.to_string()),
        ("goal", goal.to_string()),
        ("categories", map.categories.to_string()),
        ("cell", map.frame.cell.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    crate::io::write_atomic(path, &crate::io::safetensors_bytes(&tensors, Some(meta)))
}

/// Reads a goal vector file (see [`GoalEmbedding::File`]).
pub fn read_vector(path: &Path) -> Result<Vec<f32>> {
    let text = crate::io::read_text(path)?;
    let t = text.trim();
    let v: Vec<f32> = if t.starts_with('[') {
        serde_json::from_str(t).map_err(|e| Error::format(path, format!("not a JSON array of numbers: {e}")))?
    } else {
        t.split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .enumerate()
            .map(|(i, s)| s.parse::<f32>().map_err(|_| Error::format(path, format!("value {} ({s:?}) is not a number", i + 1))))
            .collect::<Result<_>>()?
    };
    if v.is_empty() || v.iter().any(|x| !x.is_finite()) {
        return Err(Error::format(path, "the goal vector is empty or holds NaN/infinity"));
    }
    Ok(v)
}

/// Runs the episode and writes its outputs; returns the result as JSON.
pub fn run_episode_job(job: &EpisodeJob, vocab: &Vocabulary) -> Result<serde_json::Value> {
    let detector = Detector::new(job.detector, vocab)?;
    let predictor = job.checkpoint.as_deref().map(Predictor::load).transpose()?;
    if let Some(p) = &predictor {
        let trained = crate::vocab::category_hash(p.categories.iter().map(String::as_str), &p.other);
        if trained != vocab.hash() {
            return Err(Error::format(
                p.path.with_file_name("config.json"),
                format!(
                    "the checkpoint was trained on {} categories (hash {trained}) but the scene would be labelled with vocabulary {} ({} categories, hash {}); pass the vocabulary of its dataset with --vocab",
                    p.categories.len(),
                    vocab.name(),
                    vocab.len(),
                    vocab.hash()
                ),
            ));
        }
    }
    // the prior only when it drives the agent (it clones the vocabulary)
    let prior = (predictor.is_none() && job.baseline == "cooccurrence").then(|| {
        let categories: Vec<String> = vocab.categories().iter().map(|c| c.name.clone()).collect();
        CooccurrencePrior::from_room_stats(vocab, &categories, Default::default())
    });
    let policy = match (&predictor, job.baseline.as_str(), &prior) {
        (Some(p), _, _) => GoalPolicy::Model(p),
        (None, _, Some(prior)) => GoalPolicy::Prior(prior),
        (None, "fbe", _) => GoalPolicy::Frontier,
        (None, "random", _) => GoalPolicy::Random,
        (None, "ground_truth", _) => GoalPolicy::Oracle,
        (None, other, _) => {
            return Err(Error::Config(format!("unknown policy {other:?}: give --checkpoint FILE or --policy fbe|random|cooccurrence|ground_truth")));
        }
    };
    let (class, split) = match vocab.find(&job.goal).map(|(l, _)| l) {
        Some(Label::Category(k)) => (GoalClass::Category(k), "seen"),
        Some(Label::Unseen(u)) => (GoalClass::Unseen(u), "unseen"),
        _ => {
            return Err(Error::Config(format!(
                "goal {:?} is not a category of vocabulary {}: the simulator's detector and success need a labelled class; use a category name and give free text with --goal-text",
                job.goal,
                vocab.name()
            )));
        }
    };
    let goal = match (&predictor, &job.embedding) {
        (None, _) => match &policy {
            // the oracle's goal input is where the goal truly is (below, once the world is built)
            GoalPolicy::Oracle => GoalInput::None,
            policy => policy.goal_input(&job.goal)?,
        },
        (Some(p), GoalEmbedding::Name) => GoalInput::Embedding(p.goal_embedding(&job.goal)?),
        (Some(_), GoalEmbedding::Text { text, encoder, weights }) => {
            let table = crate::embed::build_table(*encoder, weights, std::slice::from_ref(text), "{}", "ovexp-eval episode --goal-text")?;
            GoalInput::Embedding(table.get(text)?.to_vec())
        }
        (Some(_), GoalEmbedding::File(path)) => GoalInput::Embedding(read_vector(path)?),
    };
    if let (Some(p), GoalInput::Embedding(goal)) = (&predictor, &goal) {
        if goal.len() != p.config.embed_dim {
            return Err(Error::Config(format!("the goal embedding is {}-d but {} takes {}-d goals", goal.len(), p.path.display(), p.config.embed_dim)));
        }
    }
    // the agent makes its map the way the checkpoint's training maps were made
    let nav = match &job.checkpoint {
        Some(path) => {
            let info = super::policy::checkpoint_info(path)?;
            let nav = match &info.data_generation {
                Some(generation) => super::nav_for_dataset(&job.nav, generation),
                None => {
                    eprintln!(
                        "episode: warning: {} records no data_generation (a run of an older ovexp): the agent maps with the default settings ({} cells of {} m)",
                        info.config_path.display(),
                        job.nav.map.size,
                        job.nav.map.cell
                    );
                    job.nav.clone()
                }
            };
            if info.window > nav.map.size {
                return Err(Error::format(&info.config_path, format!("the model reads a window of {} map cells but the agent's map is {} cells wide", info.window, nav.map.size)));
            }
            nav
        }
        None => job.nav.clone(),
    };
    let job = &EpisodeJob { nav, ..job.clone() };
    job.nav.validate()?;
    let src = scene::source::discover(&job.scene)?.into_iter().next().ok_or_else(|| Error::format(&job.scene, "no scene here"))?;
    let sc = scene::load(&src, vocab, &LoadOptions::default())?;
    let id = src.id.clone();
    let mut world = NavWorld::new(&id, &sc, vocab.len(), &job.nav).with_detector(detector);
    if !world.present().contains(&class) {
        return Err(Error::Config(format!("scene {id} holds no {:?}; pick a goal the scene contains (ovexp-data inspect lists them)", job.goal)));
    }
    let ep = match job.start {
        Some((x, z, deg)) => {
            if !world.nav.is_navigable(x, z) {
                return Err(Error::Config(format!("start ({x}, {z}) is not navigable in scene {id}")));
            }
            let cell = world.nav.cell_of(x, z);
            let dist = world.distance_to_success(class, &job.nav);
            let shortest = cell.map_or(f32::INFINITY, |c| dist[c]);
            NavEpisode {
                scene: id.clone(),
                id: 0,
                start: Pose { x, z, heading: crate::sim::wrap_angle(deg.to_radians()) },
                goal: class,
                goal_name: job.goal.clone(),
                split: split.into(),
                shortest,
                rule: Default::default(),
                file_episode_id: None,
                recomputed_shortest: None,
            }
        }
        None => world
            .episodes(&[(class, job.goal.clone(), split.to_string())], 1, job.seed, &job.nav)
            .pop()
            .ok_or_else(|| Error::Config(format!("no start in scene {id} lies {} m or more from a {:?}", job.nav.min_start_distance, job.goal)))?,
    };
    std::fs::create_dir_all(&job.out).map_err(|e| Error::io(&job.out, e))?;
    let goal_points = world.goal_points(class);
    // the oracle's goal input is where the goal truly is
    let goal = if matches!(policy, GoalPolicy::Oracle) { GoalInput::TrueCells(world.oracle_goal(class)) } else { goal };
    let mut frame_error = None;
    let every = job.every.max(1);
    let mut on_frame = |r: &NavResult| {
        if frame_error.is_none() {
            frame_error = report::render_episode(r, &goal_points, &job.out.join(format!("frame-{:04}.png", r.steps))).err();
        }
    };
    let r = run_episode_with(&world, &ep, &policy, &goal, &job.nav, job.seed, Recording { keep: true, every, on_frame: &mut on_frame })?;
    if let Some(e) = frame_error {
        return Err(e);
    }
    report::render_episode(&r, &goal_points, &job.out.join("episode.png"))?;
    let mut trace = String::new();
    for (i, a) in r.actions.iter().enumerate() {
        let p = r.trajectory[i];
        trace.push_str(&json!({"step": i, "x": p.x, "z": p.z, "heading_deg": p.heading.to_degrees(), "action": a}).to_string());
        trace.push('\n');
    }
    crate::io::write_atomic(&job.out.join("trace.jsonl"), trace.as_bytes())?;
    if let (Some(prob), Some((map, center))) = (&r.last_probabilities, &r.last_prediction_input) {
        write_prediction(&job.out.join("prediction.safetensors"), map, *center, prob, &policy.name(), &job.goal)?;
    }
    let out = json!({"episode": ep, "result": r, "policy": policy.name(), "scene": job.scene.display().to_string(), "detector": world.detector.report()});
    crate::io::write_atomic(&job.out.join("result.json"), serde_json::to_string_pretty(&out).expect("serialise").as_bytes())?;
    Ok(out)
}
