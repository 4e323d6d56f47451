//! `ovexp-eval`: evaluates checkpoints offline and in closed-loop ObjectNav, and inspects
//! Habitat ObjectNav episode files.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "ovexp-eval", version, about = "OVExp evaluation: offline metrics and closed-loop ObjectNav")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate every checkpoint (epoch-*.safetensors) of the given runs on the held-out scenes:
    /// offline metrics and closed-loop ObjectNav, beside FBE, random and ground-truth baselines.
    Checkpoints {
        /// Run folders written by `ovexp-train fit` (or single checkpoint files).
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Dataset whose held-out scenes to use (default: the one the run trained on).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Closed-loop episodes per goal split (seen, unseen), spread evenly over the held-out
        /// scenes; every policy runs the same episodes (paired comparison with FBE).
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Offline (map, goal) cases per goal split.
        #[arg(long, default_value_t = 500)]
        offline_cases: usize,
        /// A quick look (the quick start's): 8 episodes and 100 offline cases per goal split
        /// unless --episodes / --offline-cases say otherwise. Its intervals are wide.
        #[arg(long)]
        quick: bool,
        /// Score FBE, random, the co-occurrence prior and the ground truth only, not the
        /// checkpoints (which still name the dataset and the AP window).
        #[arg(long)]
        baselines_only: bool,
        /// Side (m) of the window around the agent whose unexplored cells offline AP ranks,
        /// the same for every method (default: the largest window the checkpoints read). Chance
        /// AP0 and ×AP0 depend on it: compare AP only at one window.
        #[arg(long, value_name = "METRES")]
        ap_window: Option<f32>,
        /// Offline cases only where the goal is not on the input map yet (in closed loop the
        /// detector would already have it); unseen-split goals never are.
        #[arg(long)]
        goals_not_in_view: bool,
        /// Also score the room oracles offline: Eq. 6 on `p(goal | room type)` with every room's
        /// type known, and with only the rooms already entered known (a diagnostic ceiling;
        /// procedural houses only).
        #[arg(long)]
        room_oracle: bool,
        /// Score FBE and the checkpoints only, not random, the co-occurrence prior and the
        /// ground truth (a quicker run; FBE stays, every comparison is paired with it).
        #[arg(long, conflicts_with = "baselines_only")]
        skip_baselines: bool,
        /// Test-time augmentation: each checkpoint query averages its prediction over this many
        /// views of the map window, mapped back (1: none; 4: the flips; 8: flips and quarter
        /// turns). Costs as many model passes.
        #[arg(long, default_value_t = 1, value_name = "VIEWS")]
        tta: usize,
        /// Scene split to evaluate on. Scenes a checkpoint trained on are refused unless this
        /// is `train` (then the table and eval.json say NOT HELD OUT; with --habitat-episodes too).
        #[arg(long, default_value = "val")]
        split: String,
        /// Output folder (default: the first run folder).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Episode renders (PNG) for the last checkpoint.
        #[arg(long, default_value_t = 4)]
        renders: usize,
        /// Steps per episode.
        #[arg(long, default_value_t = 500)]
        max_steps: usize,
        /// Eq. 6's distance scale λ (m): long-term goals maximise P·exp(−d/λ) (PEANUT: 5).
        #[arg(long, default_value_t = 5.0, value_name = "METRES")]
        lambda: f32,
        /// A new long-term goal every this many steps, for every policy alike (PEANUT's
        /// `update_goal_freq` and the map factory's explorer: 10).
        #[arg(long, default_value_t = 10, value_name = "STEPS")]
        goal_every: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Worker threads (default: all cores); results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
        /// Closed-loop episodes from a Habitat ObjectNav file (`<split>.json.gz`, e.g. HM3D
        /// objectnav v2 val) instead of seeded ones; needs --scenes.
        #[arg(long, requires = "scenes")]
        habitat_episodes: Option<PathBuf>,
        /// HM3DSem scenes folder for --habitat-episodes (scenes matched by id).
        #[arg(long, requires = "habitat_episodes")]
        scenes: Option<PathBuf>,
        /// The vocabulary JSON the dataset was generated with (default: the embedded
        /// hm3dsem-ovexp92); checked against the hash in the dataset's manifest.
        #[arg(long)]
        vocab: Option<PathBuf>,
    },
    /// Run one closed-loop episode and render it step by step (frame-NNNN.png, episode.png,
    /// trace.jsonl, result.json) for inspection.
    Episode {
        /// The scene: a `*.semantic.glb` or a folder holding one (e.g. datasets/synth/maps/houses/ID).
        #[arg(long)]
        scene: PathBuf,
        /// Goal category (training or unseen-split name), e.g. chair.
        #[arg(long)]
        goal: String,
        /// A checkpoint to drive the agent (default: --policy).
        #[arg(long)]
        checkpoint: Option<PathBuf>,
        /// Baseline policy without a checkpoint (ground_truth: Eq. 6 on the goal's true cells).
        #[arg(long, default_value = "fbe", value_parser = ["fbe", "random", "cooccurrence", "ground_truth"])]
        policy: String,
        /// Free-text goal for the checkpoint, embedded with --encoder and --weights.
        #[arg(long, requires = "weights", conflicts_with = "goal_vector")]
        goal_text: Option<String>,
        /// Text encoder for --goal-text.
        #[arg(long, default_value = "minilm", value_parser = ["minilm", "clip"])]
        encoder: String,
        /// Encoder model folder for --goal-text.
        #[arg(long)]
        weights: Option<PathBuf>,
        /// Goal embedding from a file (JSON array or whitespace/comma separated numbers).
        #[arg(long)]
        goal_vector: Option<PathBuf>,
        /// Start pose `X,Z,HEADING_DEG` (default: a seeded start).
        #[arg(long, value_parser = parse_start)]
        start: Option<(f32, f32, f32)>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// A frame every this many steps.
        #[arg(long, default_value_t = 25)]
        every: usize,
        #[arg(long, default_value_t = 500)]
        max_steps: usize,
        /// Eq. 6's distance scale λ (m): long-term goals maximise P·exp(−d/λ) (PEANUT: 5).
        #[arg(long, default_value_t = 5.0, value_name = "METRES")]
        lambda: f32,
        /// The vocabulary JSON the scene is labelled with and the checkpoint was trained on
        /// (default: the embedded HM3DSem vocabulary).
        #[arg(long)]
        vocab: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Summarise a Habitat ObjectNav episode file (`<split>.json.gz`, with `content/` beside it).
    EpisodesInfo {
        file: PathBuf,
        /// Print the episodes as JSON lines.
        #[arg(long)]
        json: bool,
    },
}

/// The vocabulary at `path`, or the embedded one; a file that does not load is reported
/// (exit code 1).
fn load_vocab(path: Option<&std::path::Path>) -> Result<ovexp::vocab::Vocabulary, ExitCode> {
    match path {
        None => Ok(ovexp::vocab::Vocabulary::embedded().clone()),
        Some(p) => ovexp::vocab::Vocabulary::load(p).map_err(|e| {
            eprintln!("ovexp-eval: error: {e}");
            ExitCode::from(1)
        }),
    }
}

fn main() -> ExitCode {
    ovexp::io::tune_allocator();
    match Cli::parse().command {
        Command::Checkpoints {
            runs,
            data,
            mut episodes,
            mut offline_cases,
            quick,
            baselines_only,
            ap_window,
            goals_not_in_view,
            room_oracle,
            skip_baselines,
            tta,
            split,
            out,
            renders,
            max_steps,
            lambda,
            goal_every,
            seed,
            threads,
            habitat_episodes,
            scenes,
            vocab,
        } => {
            if let Some(t) = threads {
                if t == 0 {
                    eprintln!("error: --threads must be at least 1");
                    return ExitCode::from(2);
                }
                if let Err(e) = rayon::ThreadPoolBuilder::new().num_threads(t).build_global() {
                    eprintln!("error: setting up the thread pool: {e}");
                    return ExitCode::FAILURE;
                }
            }
            if quick {
                let given = |flag: &str| std::env::args().any(|a| a == flag || a.starts_with(&format!("{flag}=")));
                if !given("--episodes") {
                    episodes = 8;
                }
                if !given("--offline-cases") {
                    offline_cases = 100;
                }
            }
            let out = out.unwrap_or_else(|| if runs[0].is_dir() { runs[0].clone() } else { runs[0].parent().map(PathBuf::from).unwrap_or_default() });
            if goal_every == 0 {
                eprintln!("error: --goal-every must be at least 1 (steps between long-term goals; PEANUT: 10)");
                return ExitCode::from(2);
            }
            let mut nav = ovexp::eval::nav::NavConfig { max_steps, lambda, ..Default::default() };
            nav.explore.goal_every = goal_every;
            let job = ovexp::eval::CheckpointsJob {
                runs,
                data,
                episodes,
                offline_cases,
                split,
                baselines_only,
                ap_window,
                goals_not_in_view,
                room_oracle,
                skip_baselines,
                tta,
                out: out.clone(),
                seed,
                renders,
                nav,
                progress: true,
                habitat: habitat_episodes.zip(scenes),
            };
            let vocab = match load_vocab(vocab.as_deref()) {
                Ok(v) => v,
                Err(code) => return code,
            };
            match ovexp::eval::run_checkpoints(&job, &vocab) {
                Ok(report) => {
                    if report.held_out {
                        println!("scenes: {} of split {} of {}, held out from every checkpoint's training", report.scenes.len(), report.split, report.dataset);
                    } else if !report.trained_scenes_evaluated.is_empty() {
                        println!(
                            "scenes: {} of split {} of {} — NOT HELD OUT: the checkpoints trained on {} of them",
                            report.scenes.len(),
                            report.split,
                            report.dataset,
                            report.trained_scenes_evaluated.len()
                        );
                    } else {
                        println!("scenes: {} of split {} of {} — held-out status unchecked (see the warnings)", report.scenes.len(), report.split, report.dataset);
                    }
                    print!("{}", ovexp::eval::report::table(&report.rows));
                    println!(
                        "AP, AP0 (chance): over the unexplored cells of a {:.1} m window around the agent ({} cells), the same for every method",
                        report.ap_window_m, report.ap_window_cells
                    );
                    println!(
                        "eval: {} checkpoints, {} episodes per policy on {} scenes, {:.2} episodes/s ({} threads) → {}/eval.{{json,csv,png}}",
                        report.checkpoints.len(),
                        report.episodes.len(),
                        report.scenes.len(),
                        report.episodes_per_second,
                        report.threads,
                        out.display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("ovexp-eval: error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Command::Episode { scene, goal, checkpoint, policy, goal_text, encoder, weights, goal_vector, start, seed, every, max_steps, lambda, vocab, out } => {
            use ovexp::eval::watch::{EpisodeJob, GoalEmbedding};
            let embedding = match (goal_text, goal_vector) {
                (Some(text), _) => {
                    let encoder = if encoder == "clip" { ovexp::embed::EncoderKind::Clip } else { ovexp::embed::EncoderKind::MiniLm };
                    GoalEmbedding::Text { text, encoder, weights: weights.expect("clap requires --weights") }
                }
                (None, Some(f)) => GoalEmbedding::File(f),
                (None, None) => GoalEmbedding::Name,
            };
            let nav = ovexp::eval::nav::NavConfig { max_steps, lambda, ..Default::default() };
            let job = EpisodeJob { checkpoint, baseline: policy, scene, goal, embedding, start, seed, every, nav, out: out.clone() };
            let vocab = match load_vocab(vocab.as_deref()) {
                Ok(v) => v,
                Err(code) => return code,
            };
            match ovexp::eval::watch::run_episode_job(&job, &vocab) {
                Ok(v) => {
                    let r = &v["result"];
                    println!(
                        "episode: {} goal {} — success {} spl {:.3} steps {} path {:.2} m, distance to goal {:.2} m → {}/{{episode.png,frame-*.png,trace.jsonl,result.json}}",
                        v["policy"].as_str().unwrap_or(""),
                        r["goal"].as_str().unwrap_or(""),
                        r["success"],
                        r["spl"].as_f64().unwrap_or(0.0),
                        r["steps"],
                        r["path_length"].as_f64().unwrap_or(0.0),
                        r["distance_to_goal"].as_f64().unwrap_or(f64::NAN),
                        out.display()
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("ovexp-eval: error: {e}");
                    ExitCode::from(1)
                }
            }
        }
        Command::EpisodesInfo { file, json } => match ovexp::eval::episodes::EpisodeSet::load(&file) {
            Ok(set) => {
                if json {
                    for e in &set.episodes {
                        println!("{}", serde_json::to_string(e).expect("episodes serialise"));
                    }
                } else {
                    print!("{}", set.summary());
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("ovexp-eval: error: {e}");
                ExitCode::from(1)
            }
        },
    }
}

fn parse_start(s: &str) -> Result<(f32, f32, f32), String> {
    let v: Vec<f32> = s.split(',').map(|p| p.trim().parse::<f32>().map_err(|_| format!("{p:?} is not a number"))).collect::<Result<_, _>>()?;
    match v[..] {
        [x, z, h] => Ok((x, z, h)),
        _ => Err("expected X,Z,HEADING_DEG (three numbers)".into()),
    }
}
