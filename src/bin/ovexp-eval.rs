//! `ovexp-eval`: evaluates checkpoints offline and in closed-loop ObjectNav.
//!
//! Checkpoint evaluation lands with the evaluation work; until then this binary answers with a
//! clear message instead of pretending to evaluate.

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
    /// Evaluate every checkpoint of the given runs (not available in this version).
    Checkpoints {
        runs: Vec<std::path::PathBuf>,
    },
}

fn main() -> ExitCode {
    let Cli { command: Command::Checkpoints { .. } } = Cli::parse();
    eprintln!("ovexp-eval: error: `checkpoints` is not available in ovexp {} yet.", env!("CARGO_PKG_VERSION"));
    ExitCode::from(2)
}
