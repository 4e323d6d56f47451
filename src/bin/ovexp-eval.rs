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
        /// Closed-loop episodes per held-out scene and goal split (seen, unseen).
        #[arg(long, default_value_t = 4)]
        episodes: usize,
        /// Offline (map, goal) cases per goal split.
        #[arg(long, default_value_t = 40)]
        offline_cases: usize,
        /// Scene split to evaluate on.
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
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Worker threads (default: all cores); results do not depend on it.
        #[arg(long)]
        threads: Option<usize>,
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
    match Cli::parse().command {
        Command::Checkpoints { runs, data, episodes, offline_cases, split, out, renders, max_steps, seed, threads } => {
            if let Some(t) = threads {
                let _ = rayon::ThreadPoolBuilder::new().num_threads(t.max(1)).build_global();
            }
            let out = out.unwrap_or_else(|| if runs[0].is_dir() { runs[0].clone() } else { runs[0].parent().map(PathBuf::from).unwrap_or_default() });
            let nav = ovexp::eval::nav::NavConfig { max_steps, ..Default::default() };
            let job = ovexp::eval::CheckpointsJob { runs, data, episodes, offline_cases, split, out: out.clone(), seed, renders, nav, progress: true };
            match ovexp::eval::run_checkpoints(&job, ovexp::vocab::Vocabulary::embedded()) {
                Ok(report) => {
                    print!("{}", ovexp::eval::report::table(&report.rows));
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
