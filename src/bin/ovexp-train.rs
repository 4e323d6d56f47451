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
        #[arg(long, conflicts_with = "overwrite")]
        resume: bool,
        /// Replace the run in --out (its checkpoints, config.json, metrics, curves and resume
        /// state are removed first). Without it or --resume, an --out holding a run is refused.
        #[arg(long)]
        overwrite: bool,
        /// Backend: flex (CPU, default), ndarray (CPU), wgpu (GPU, needs `--features wgpu`).
        #[arg(long, default_value = "flex")]
        device: String,
        /// The vocabulary JSON the dataset was generated with (default: the embedded
        /// hm3dsem-ovexp92); checked against the hash in the dataset's manifest.
        #[arg(long)]
        vocab: Option<PathBuf>,
    },
    /// Write the prepared samples `fit` trains on (the same batches, crops, augmentation, goals
    /// and targets, in order) and the validation batches as safetensors, for other frameworks:
    /// `python scripts/torch_train.py OUT` trains the PyTorch reference on them.
    Export {
        config: PathBuf,
        /// Dataset folder (overrides [data] dir).
        #[arg(long)]
        data: Option<PathBuf>,
        /// Export folder.
        #[arg(long)]
        out: PathBuf,
        /// Training steps to export (default: the whole schedule).
        #[arg(long)]
        steps: Option<usize>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// The vocabulary JSON the dataset was generated with (default: the embedded one).
        #[arg(long)]
        vocab: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    ovexp::io::tune_allocator();
    let result = match Cli::parse().command {
        Command::Fit { config, data, out, max_steps, threads, resume, overwrite, device, vocab } => {
            load_vocab(&vocab).and_then(|v| run(config, data, out, max_steps, threads, (resume, overwrite), device, &v))
        }
        Command::Export { config, data, out, steps, threads, vocab } => load_vocab(&vocab).and_then(|v| export(config, data, out, steps, threads, &v)),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ovexp-train: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn setup(config: &std::path::Path, data: Option<PathBuf>, threads: Option<usize>) -> anyhow::Result<ovexp::train::TrainConfig> {
    if let Some(t) = threads {
        anyhow::ensure!(t >= 1, "--threads must be at least 1");
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global()?;
    }
    let mut cfg = ovexp::train::TrainConfig::load(config)?;
    if let Some(d) = data {
        cfg.data.dir = d;
    }
    Ok(cfg)
}

fn export(config: PathBuf, data: Option<PathBuf>, out: PathBuf, steps: Option<usize>, threads: Option<usize>, vocab: &ovexp::vocab::Vocabulary) -> anyhow::Result<()> {
    let cfg = setup(&config, data, threads)?;
    let job = ovexp::train::export::ExportJob { config: cfg, out: out.clone(), steps, progress: true };
    let r = ovexp::train::export::export(&job, vocab)?;
    eprintln!(
        "export: {} training steps ({} samples), {} validation batches ({} samples), {:.1} MB → {}",
        r.train_steps,
        r.train_samples,
        r.val_batches,
        r.val_samples,
        r.bytes as f64 / 1e6,
        out.display()
    );
    Ok(())
}

/// The vocabulary at `path`, or the embedded one.
fn load_vocab(path: &Option<PathBuf>) -> anyhow::Result<ovexp::vocab::Vocabulary> {
    Ok(match path {
        Some(p) => ovexp::vocab::Vocabulary::load(p)?,
        None => ovexp::vocab::Vocabulary::embedded().clone(),
    })
}

#[allow(clippy::too_many_arguments)]
fn run(
    config: PathBuf,
    data: Option<PathBuf>,
    out: PathBuf,
    max_steps: Option<usize>,
    threads: Option<usize>,
    (resume, overwrite): (bool, bool),
    device: String,
    vocab: &ovexp::vocab::Vocabulary,
) -> anyhow::Result<()> {
    let cfg = setup(&config, data, threads)?;
    let job = ovexp::train::FitJob { config: cfg, out: out.clone(), max_steps, progress: true, resume, overwrite, device };
    let r = ovexp::train::fit(&job, vocab)?;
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
