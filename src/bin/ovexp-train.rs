//! `ovexp-train`: trains the OVExp goal predictor on language maps built on the fly from a
//! dataset made by `ovexp-data generate` (`fit`), and exports the prepared samples for other
//! frameworks (`export`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use ovexp::cli::{self, Common, Device};

#[derive(Parser)]
#[command(name = "ovexp-train", version, about = "OVExp goal-predictor training (text-only, on language maps)", after_help = cli::EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train from a TOML config (train_configs/demo.toml, train_configs/paper.toml).
    Fit {
        #[arg(help_heading = cli::INPUT)]
        config: PathBuf,
        /// Dataset folder (overrides [data] dir).
        #[arg(long, value_name = "DIR", help_heading = cli::INPUT)]
        data: Option<PathBuf>,
        /// Stop after N optimisation steps (smoke test of any config).
        #[arg(long, value_name = "N", help_heading = cli::SIZE)]
        max_steps: Option<usize>,
        /// Run folder for checkpoints, config.json and metrics.jsonl.
        #[arg(long, value_name = "DIR", default_value = "checkpoints/run", help_heading = cli::OUTPUT)]
        out: PathBuf,
        /// Continue an interrupted run in --out from its last completed epoch.
        #[arg(long, conflicts_with = "overwrite", help_heading = cli::OUTPUT)]
        resume: bool,
        /// Replace the run in --out (its checkpoints, config.json, metrics, curves and resume
        /// state are removed first). Without it or --resume, an --out holding a run is refused.
        #[arg(long, help_heading = cli::OUTPUT)]
        overwrite: bool,
        /// Backend (wgpu needs a build with `--features wgpu`).
        #[arg(long, value_enum, default_value_t = Device::Flex, help_heading = cli::COMMON)]
        device: Device,
        #[command(flatten)]
        common: Common,
    },
    /// Write the prepared samples `fit` trains on (the same batches, crops, augmentation, goals
    /// and targets, in order) and the validation batches as safetensors, for other frameworks:
    /// `python scripts/torch_train.py OUT` trains the PyTorch reference on them.
    Export {
        #[arg(help_heading = cli::INPUT)]
        config: PathBuf,
        /// Dataset folder (overrides [data] dir).
        #[arg(long, value_name = "DIR", help_heading = cli::INPUT)]
        data: Option<PathBuf>,
        /// Training steps to export (default: the whole schedule), as `fit --max-steps`.
        #[arg(long, value_name = "N", alias = "steps", help_heading = cli::SIZE)]
        max_steps: Option<usize>,
        /// Export folder.
        #[arg(long, value_name = "DIR", help_heading = cli::OUTPUT)]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
}

fn main() -> ExitCode {
    ovexp::io::tune_allocator();
    cli::exit_code("ovexp-train", run(cli::parse::<Cli>()))
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Fit { config, data, max_steps, out, resume, overwrite, device, common } => {
            let vocab = common.setup()?;
            let cfg = load_config(&config, data)?;
            let job = ovexp::train::FitJob { config: cfg, out: out.clone(), max_steps, progress: true, resume, overwrite, device: device.name().into() };
            let r = ovexp::train::fit(&job, &vocab)?;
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
        }
        Command::Export { config, data, max_steps, out, common } => {
            let vocab = common.setup()?;
            let cfg = load_config(&config, data)?;
            let job = ovexp::train::export::ExportJob { config: cfg, out: out.clone(), steps: max_steps, progress: true };
            let r = ovexp::train::export::export(&job, &vocab)?;
            eprintln!(
                "export: {} training steps ({} samples), {} validation batches ({} samples), {:.1} MB → {}",
                r.train_steps,
                r.train_samples,
                r.val_batches,
                r.val_samples,
                r.bytes as f64 / 1e6,
                out.display()
            );
        }
    }
    Ok(())
}

/// The training config at `config`, its dataset folder replaced by `data` when given.
fn load_config(config: &Path, data: Option<PathBuf>) -> anyhow::Result<ovexp::train::TrainConfig> {
    let mut cfg = ovexp::train::TrainConfig::load(config)?;
    if let Some(d) = data {
        cfg.data.dir = d;
    }
    Ok(cfg)
}
