//! `ovexp-data`: scenes in, training data out. Subcommands: `synth` (procedural HM3DSem-style
//! houses) and `inspect` (scene summaries and top-down renders).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};

use ovexp::scene::{self, LoadOptions};
use ovexp::vocab::Vocabulary;

#[derive(Parser)]
#[command(name = "ovexp-data", version, about = "OVExp dataset factory: scenes → semantic maps")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Generate procedural HM3DSem-style houses in HM3DSem format.
    Synth {
        /// Number of houses.
        #[arg(long, default_value_t = 10)]
        count: usize,
        /// Seed; the same seed gives byte-identical files.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Output dataset root (houses go to <out>/{train,val}/NNNNN-<id>/).
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Summarise scenes: objects per category and region, bounds, floor area, unknown colours.
    Inspect {
        /// A scene folder, a .semantic.glb file, or a dataset root with train/val/minival folders.
        path: PathBuf,
        /// Also write a top-down render with a legend (one file per scene: <stem>-<id>.png if several).
        #[arg(long)]
        png: Option<PathBuf>,
        /// Print JSON lines instead of text.
        #[arg(long)]
        json: bool,
        /// Voxel edge in metres.
        #[arg(long, default_value_t = 0.05)]
        voxel_size: f32,
        /// Vocabulary JSON (default: the embedded hm3dsem-ovexp92).
        #[arg(long)]
        vocab: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("ovexp-data: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn load_vocab(path: &Option<PathBuf>) -> anyhow::Result<Vocabulary> {
    Ok(match path {
        Some(p) => Vocabulary::load(p)?,
        None => Vocabulary::embedded().clone(),
    })
}

fn set_threads(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(t) = threads {
        if t == 0 {
            bail!("--threads must be at least 1");
        }
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().context("setting up the thread pool")?;
    }
    Ok(())
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Synth { count, seed, out, threads } => {
            set_threads(threads)?;
            let vocab = Vocabulary::embedded();
            let t0 = std::time::Instant::now();
            let cfg = ovexp::synth::SynthConfig { count, seed, out: out.clone() };
            let s = ovexp::synth::run(&cfg, vocab)?;
            eprintln!(
                "synth: {} houses, {} instances, {} distinct categories, {:.1} MB in {:.1} s → {}",
                s.houses,
                s.instances,
                s.categories,
                s.bytes as f64 / 1e6,
                t0.elapsed().as_secs_f64(),
                out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        Command::Inspect { path, png, json, voxel_size, vocab } => {
            let vocab = load_vocab(&vocab)?;
            let sources = scene::discover(&path)?;
            let opts = LoadOptions { voxel_size };
            let mut failed = 0usize;
            for src in &sources {
                let t0 = std::time::Instant::now();
                let sc = match scene::load(src, &vocab, &opts) {
                    Ok(s) => s,
                    Err(e) => {
                        eprintln!("ovexp-data: scene {} skipped: {e}", src.id);
                        failed += 1;
                        continue;
                    }
                };
                let summary = ovexp::inspect::summarize(&sc, &vocab);
                if json {
                    println!("{}", serde_json::to_string(&summary)?);
                } else {
                    print!("{summary}");
                    println!("  loaded in {:.2} s", t0.elapsed().as_secs_f64());
                }
                if let Some(p) = &png {
                    let target = if sources.len() == 1 { p.clone() } else { per_scene_path(p, &sc.id) };
                    ovexp::inspect::render_top_down(&sc, &vocab, &target)?;
                    eprintln!("wrote {}", target.display());
                }
            }
            if failed > 0 {
                eprintln!("ovexp-data: {failed} of {} scenes failed to load", sources.len());
                return Ok(ExitCode::from(1));
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn per_scene_path(p: &Path, id: &str) -> PathBuf {
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    p.with_file_name(format!("{stem}-{id}.png"))
}
