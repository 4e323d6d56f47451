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
    /// Evaluate every checkpoint of the given runs (not available in this version).
    Checkpoints { runs: Vec<PathBuf> },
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
        Command::Checkpoints { .. } => {
            eprintln!("ovexp-eval: error: `checkpoints` is not available in ovexp {} yet.", env!("CARGO_PKG_VERSION"));
            ExitCode::from(2)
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
