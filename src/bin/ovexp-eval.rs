//! `ovexp-eval`: evaluates checkpoints offline and in closed-loop ObjectNav (`checkpoints`, and
//! the research diagnostics of a study file: `study`), runs one episode step by step
//! (`episode`), and inspects Habitat ObjectNav episode files (`episodes-info`).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Parser, Subcommand};

use ovexp::cli::{self, Common, DetectorArgs, Encoder, Policy};
use ovexp::eval::study::{self, Study};
use ovexp::eval::{EvalJob, EvalReport};

#[derive(Parser)]
#[command(name = "ovexp-eval", version, about = "OVExp evaluation: offline metrics and closed-loop ObjectNav", after_help = cli::EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate every checkpoint of the given runs on the held-out scenes, beside the baselines.
    ///
    /// Every checkpoint (epoch-*.safetensors) is scored offline and in closed-loop ObjectNav,
    /// beside FBE, random goals, the co-occurrence prior and the ground truth, with the paper's
    /// settings (λ = 5 m, a long-term goal every 10 steps, 500 steps; AP window: the largest
    /// the checkpoints read). Research diagnostics: `ovexp-eval study`.
    Checkpoints {
        /// Run folders written by `ovexp-train fit` (or single checkpoint files).
        #[arg(required = true, help_heading = cli::INPUT)]
        runs: Vec<PathBuf>,
        /// Dataset whose held-out scenes to use (default: the one the run trained on).
        #[arg(long, value_name = "DIR", help_heading = cli::INPUT)]
        data: Option<PathBuf>,
        /// Scene split to evaluate on. Scenes a checkpoint trained on are refused unless this
        /// is `train` (then the table and eval.json say NOT HELD OUT; with --habitat-episodes too).
        #[arg(long, default_value = "val", help_heading = cli::INPUT)]
        split: String,
        /// Closed-loop episodes from a Habitat ObjectNav file (`<split>.json.gz`, e.g. HM3D
        /// objectnav v2 val) instead of seeded ones, scored by Habitat's rules (success within
        /// 0.1 m of a view point, SPL with the file's geodesic distance); needs --scenes, not
        /// --data (the checkpoint's config gives the map settings; no offline metrics).
        #[arg(long, value_name = "FILE", requires = "scenes", help_heading = cli::INPUT)]
        habitat_episodes: Option<PathBuf>,
        /// HM3DSem scenes folder for --habitat-episodes (scenes matched by id).
        #[arg(long, value_name = "DIR", requires = "habitat_episodes", help_heading = cli::INPUT)]
        scenes: Option<PathBuf>,
        /// The checkpoints' text-encoder weights (a model folder, e.g. all-MiniLM-L6-v2's), to
        /// embed goal names of --habitat-episodes outside their embedding table (HM3D-OVON's
        /// open-vocabulary goals) and the raw names of open-vocabulary test maps that no shipped
        /// or cached table holds.
        #[arg(long, value_name = "DIR", help_heading = cli::INPUT)]
        encoder_weights: Option<PathBuf>,
        /// Closed-loop episodes per goal split (seen, unseen), spread evenly over the held-out
        /// scenes; every policy runs the same episodes (paired comparison with FBE). With
        /// --habitat-episodes: N of the file's episodes, a seeded sample spread over its scenes.
        /// [default: 100; 8 with --quick; with --habitat-episodes every one, 16 with --quick]
        #[arg(long, value_name = "N", help_heading = cli::SIZE)]
        episodes: Option<usize>,
        /// Offline (map, goal) cases per goal split. [default: 500; 100 with --quick]
        #[arg(long, value_name = "N", help_heading = cli::SIZE)]
        offline_cases: Option<usize>,
        /// A quick look (the quick start's): 8 episodes and 100 offline cases per goal split
        /// unless --episodes / --offline-cases say otherwise. Its intervals are wide.
        #[arg(long, help_heading = cli::SIZE)]
        quick: bool,
        /// Seed of the episodes, the offline cases and the intervals.
        #[arg(long, default_value_t = 0, help_heading = cli::SIZE)]
        seed: u64,
        /// Output folder (default: the first run folder).
        #[arg(long, value_name = "DIR", help_heading = cli::OUTPUT)]
        out: Option<PathBuf>,
        /// Episode renders (PNG) for the last checkpoint.
        #[arg(long, value_name = "N", default_value_t = study::RENDERS, help_heading = cli::OUTPUT)]
        renders: usize,
        /// Print the full table (every column of eval.csv) instead of the compact one.
        #[arg(long, help_heading = cli::OUTPUT)]
        wide: bool,
        #[command(flatten)]
        detector: DetectorArgs,
        #[command(flatten)]
        test_maps: cli::TestMapArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Research diagnostics described by a study file (TOML; examples in docs/studies/).
    ///
    /// The study names the runs, data and sizes as `checkpoints` takes them, which methods to
    /// score in table order (`methods`: random, cooccurrence, ground_truth, room_oracle_all,
    /// room_oracle_entered, room_oracle_doors, checkpoints; FBE always first) and `[settings]`
    /// (lambda, goal_every, max_steps, ap_window, goals_not_in_view, tta, detector, test_maps,
    /// feature_noise).
    Study {
        /// The study file.
        #[arg(value_name = "STUDY.toml", help_heading = cli::INPUT)]
        study: PathBuf,
        /// A quick look: 8 episodes and 100 offline cases per goal split unless the study
        /// gives `episodes` / `offline_cases`.
        #[arg(long, help_heading = cli::SIZE)]
        quick: bool,
        /// Output folder (default: the study's `out`, else the first run folder).
        #[arg(long, value_name = "DIR", help_heading = cli::OUTPUT)]
        out: Option<PathBuf>,
        /// Print the full table (every column of eval.csv) instead of the compact one.
        #[arg(long, help_heading = cli::OUTPUT)]
        wide: bool,
        #[command(flatten)]
        common: Common,
    },
    /// Run one closed-loop episode and render it step by step (frame-NNNN.png, episode.png,
    /// trace.jsonl, result.json) for inspection.
    Episode {
        /// The scene: a `*.semantic.glb` or a folder holding one (e.g. datasets/synth/maps/houses/ID).
        #[arg(long, help_heading = cli::INPUT)]
        scene: PathBuf,
        /// Goal category (training or unseen-split name), e.g. chair.
        #[arg(long, help_heading = cli::INPUT)]
        goal: String,
        /// Start pose `X,Z,HEADING_DEG` (default: a seeded start).
        #[arg(long, value_parser = parse_start, help_heading = cli::INPUT)]
        start: Option<(f32, f32, f32)>,
        /// A checkpoint to drive the agent (default: --policy).
        #[arg(long, value_name = "FILE", help_heading = cli::METHOD)]
        checkpoint: Option<PathBuf>,
        /// Baseline policy without a checkpoint (ground_truth: Eq. 6 on the goal's true cells).
        #[arg(long, value_enum, default_value_t = Policy::Fbe, help_heading = cli::METHOD)]
        policy: Policy,
        /// Free-text goal for the checkpoint, embedded with --encoder and --weights.
        #[arg(long, requires = "weights", conflicts_with = "goal_vector", help_heading = cli::METHOD)]
        goal_text: Option<String>,
        /// Text encoder for --goal-text.
        #[arg(long, value_enum, default_value_t = Encoder::Minilm, help_heading = cli::METHOD)]
        encoder: Encoder,
        /// Encoder model folder for --goal-text.
        #[arg(long, value_name = "DIR", help_heading = cli::METHOD)]
        weights: Option<PathBuf>,
        /// Goal embedding from a file (JSON array or whitespace/comma separated numbers).
        #[arg(long, value_name = "FILE", help_heading = cli::METHOD)]
        goal_vector: Option<PathBuf>,
        /// Eq. 6's distance scale λ (m): long-term goals maximise P·exp(−d/λ) (PEANUT: 5).
        #[arg(long, default_value_t = ovexp::plan::LAMBDA, value_name = "METRES", help_heading = cli::METHOD)]
        lambda: f32,
        /// A new long-term goal every this many steps (PEANUT's `update_goal_freq` and the map
        /// factory's explorer: 10), as `checkpoints` plans.
        #[arg(long, default_value_t = 10, value_name = "STEPS", value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..), help_heading = cli::METHOD)]
        goal_every: usize,
        #[arg(long, default_value_t = 0, help_heading = cli::METHOD)]
        seed: u64,
        #[arg(long, value_name = "STEPS", default_value_t = 500, help_heading = cli::SIZE)]
        max_steps: usize,
        /// A frame every this many steps.
        #[arg(long, value_name = "STEPS", default_value_t = 25, help_heading = cli::OUTPUT)]
        every: usize,
        #[arg(long, value_name = "DIR", help_heading = cli::OUTPUT)]
        out: PathBuf,
        #[command(flatten)]
        detector: DetectorArgs,
        #[command(flatten)]
        common: Common,
    },
    /// Summarise a Habitat ObjectNav episode file (`<split>.json.gz`, with `content/` beside it).
    EpisodesInfo {
        file: PathBuf,
        /// Print the episodes as JSON lines.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    ovexp::io::tune_allocator();
    cli::exit_code("ovexp-eval", run(cli::parse::<Cli>()))
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Checkpoints { runs, data, split, habitat_episodes, scenes, encoder_weights, episodes, offline_cases, quick, seed, out, renders, wide, detector, test_maps, common } => {
            let vocab = common.setup()?;
            let mut job = EvalJob::checkpoints(runs);
            if let Some(out) = out {
                job.out = out;
            }
            let habitat = habitat_episodes.zip(scenes).map(|(file, scenes)| ovexp::eval::habitat::HabitatJob { file, scenes, sample: study::habitat_sample(episodes, quick) });
            let (episodes, offline_cases) = study::sizes(episodes, offline_cases, quick);
            job = EvalJob { data, split, episodes, offline_cases, seed, renders, progress: true, habitat, encoder_weights, ..job };
            job.settings.detector = detector.config();
            (job.settings.test_maps, job.settings.feature_noise) = test_maps.settings();
            let report = ovexp::eval::run_eval(&job, &vocab)?;
            print_report(&report, &job, wide);
            Ok(())
        }
        Command::Study { study, quick, out, wide, common } => {
            let vocab = common.setup()?;
            let job = Study::load(&study)?.job(quick, out);
            let report = ovexp::eval::run_eval(&job, &vocab).with_context(|| format!("study {}", study.display()))?;
            print_report(&report, &job, wide);
            Ok(())
        }
        Command::Episode {
            scene,
            goal,
            start,
            checkpoint,
            policy,
            goal_text,
            encoder,
            weights,
            goal_vector,
            lambda,
            goal_every,
            seed,
            max_steps,
            every,
            out,
            detector,
            common,
        } => {
            use ovexp::eval::episode::{EpisodeJob, GoalEmbedding};
            let vocab = common.setup()?;
            let embedding = match (goal_text, goal_vector) {
                (Some(text), _) => GoalEmbedding::Text { text, encoder: encoder.into(), weights: weights.expect("clap requires --weights") },
                (None, Some(f)) => GoalEmbedding::File(f),
                (None, None) => GoalEmbedding::Name,
            };
            let settings = study::Settings { lambda, goal_every, max_steps, ..Default::default() };
            let job = EpisodeJob {
                checkpoint,
                baseline: policy.name().into(),
                scene,
                goal,
                embedding,
                start,
                seed,
                every,
                nav: settings.nav(),
                detector: detector.config(),
                out: out.clone(),
            };
            let v = ovexp::eval::episode::run_episode_job(&job, &vocab)?;
            let r = &v["result"];
            println!(
                "episode: {} goal {} — success {} spl {:.3} steps {} path {:.2} m, distance to goal {:.2} m ({}) → {}/{{episode.png,frame-*.png,trace.jsonl,result.json}}",
                v["policy"].as_str().unwrap_or(""),
                r["goal"].as_str().unwrap_or(""),
                r["success"],
                r["spl"].as_f64().unwrap_or(0.0),
                r["steps"],
                r["path_length"].as_f64().unwrap_or(0.0),
                r["distance_to_goal"].as_f64().unwrap_or(f64::NAN),
                v["detector"]["label"].as_str().unwrap_or(""),
                out.display()
            );
            Ok(())
        }
        Command::EpisodesInfo { file, json } => {
            let set = ovexp::eval::episodes::EpisodeSet::load(&file)?;
            if json {
                for e in &set.episodes {
                    println!("{}", serde_json::to_string(e)?);
                }
            } else {
                print!("{}", set.summary());
            }
            Ok(())
        }
    }
}

/// What an evaluation prints on stdout: the scenes and whether they are held out, the table
/// (compact, or every column with `wide`), the AP window and where the outputs went.
fn print_report(report: &EvalReport, job: &EvalJob, wide: bool) {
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
    println!("{}", report.detector.label);
    if wide {
        print!("{}", ovexp::eval::report::table(&report.rows));
    } else {
        print!("{}", ovexp::eval::report::compact_table(&report.rows));
    }
    println!("success rule: {}", report.success_rule);
    if let Some(n) = report.habitat_sampled {
        println!("{}", ovexp::eval::habitat::skipped_line(&report.skipped_episodes, n));
    }
    if let Some(g) = &report.geodesic_check {
        println!("{}", g.line());
    }
    println!("AP, AP0 (chance): over the unexplored cells of a {:.1} m window around the agent ({} cells), the same for every method", report.ap_window_m, report.ap_window_cells);
    println!(
        "eval: {} checkpoints, {} episodes per policy on {} scenes, {:.2} episodes/s ({} threads) → {}/eval.{{json,csv,png}}",
        report.checkpoints.len(),
        report.episodes.len(),
        report.scenes.len(),
        report.episodes_per_second,
        report.threads,
        job.out.display()
    );
}

fn parse_start(s: &str) -> Result<(f32, f32, f32), String> {
    let v: Vec<f32> = s.split(',').map(|p| p.trim().parse::<f32>().map_err(|_| format!("{p:?} is not a number"))).collect::<Result<_, _>>()?;
    match v[..] {
        [x, z, h] => Ok((x, z, h)),
        _ => Err("expected X,Z,HEADING_DEG (three numbers)".into()),
    }
}
