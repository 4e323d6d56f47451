//! `ovexp-train`: trains the OVExp goal predictor on language maps built on the fly from a
//! dataset made by `ovexp-data generate`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "ovexp-train", version, about = "OVExp goal-predictor training (text-only, on language maps)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train from a TOML config (train_configs/demo.toml, train_configs/paper.toml).
    Fit {
        config: PathBuf,
        /// Dataset folder (overrides [data] dir).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Run folder for checkpoints, config.json and metrics.jsonl.
        #[arg(long, default_value = "checkpoints/run")]
        out: PathBuf,
        /// Stop after N optimisation steps (smoke test of any config).
        #[arg(long)]
        max_steps: Option<usize>,
        /// Worker threads for decoding and augmentation (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Continue an interrupted run in --out from its last completed epoch.
        #[arg(long)]
        resume: bool,
        /// Backend: flex (CPU, default), ndarray (CPU), wgpu (GPU, needs `--features wgpu`).
        #[arg(long, default_value = "flex")]
        device: String,
    },
}

fn main() -> ExitCode {
    let Cli { command: Command::Fit { config, data, out, max_steps, threads, resume, device } } = Cli::parse();
    match run(config, data, out, max_steps, threads, resume, device) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ovexp-train: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run(config: PathBuf, data: Option<PathBuf>, out: PathBuf, max_steps: Option<usize>, threads: Option<usize>, resume: bool, device: String) -> anyhow::Result<()> {
    if let Some(t) = threads {
        anyhow::ensure!(t >= 1, "--threads must be at least 1");
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global()?;
    }
    let mut cfg = ovexp::train::TrainConfig::load(&config)?;
    if let Some(d) = data {
        cfg.data.dir = d;
    }
    let job = ovexp::train::FitJob { config: cfg, out: out.clone(), max_steps, progress: true, resume, device };
    let r = ovexp::train::fit(&job, ovexp::vocab::Vocabulary::embedded())?;
    eprintln!(
        "fit: {} steps, {} samples in {:.1} s ({:.2} samples/s), loss {:.4} → {:.4}, best val {} → {}",
        r.steps,
        r.samples,
        r.seconds,
        r.samples as f64 / r.seconds.max(1e-9),
        r.first_loss,
        r.last_loss,
        r.best_val_loss.map(|v| format!("{v:.4}")).unwrap_or_else(|| "n/a".into()),
        out.display()
    );
    Ok(())
}
