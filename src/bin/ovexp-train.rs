//! `ovexp-train`: trains the OVExp goal predictor on language maps.
//!
//! The `fit` subcommand lands with the goal-predictor work (model, loader, optimiser); until
//! then this binary answers every call with a clear message instead of pretending to train.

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
    /// Train from a TOML config (not available in this version).
    Fit {
        /// Training config (train_configs/*.toml).
        config: std::path::PathBuf,
    },
}

fn main() -> ExitCode {
    let Cli { command: Command::Fit { config } } = Cli::parse();
    eprintln!(
        "ovexp-train: error: `fit` is not available in ovexp {} yet; {} was not read. \
         Today the toolkit generates and inspects scenes (`ovexp-data synth`, `ovexp-data inspect`).",
        env!("CARGO_PKG_VERSION"),
        config.display()
    );
    ExitCode::from(2)
}
