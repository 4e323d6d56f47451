//! `ovexp-data`: scenes in, training data out. Subcommands: `generate` (exploration episodes →
//! compressed categorical maps), `verify`, `info` (a dataset's storeys, episodes and categories),
//! `render`, `merge`, `synth` (procedural HM3DSem-style houses) and `inspect` (scene summaries
//! and top-down renders).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::{Parser, Subcommand};

use ovexp::cli::{self, Common, Encoder};
use ovexp::factory::{GenerateConfig, GenerateJob};
use ovexp::scene::{self, LoadOptions};
use ovexp::store::Dataset;
use ovexp::vocab::Vocabulary;

#[derive(Parser)]
#[command(name = "ovexp-data", version, about = "OVExp dataset factory: scenes → semantic maps", after_help = cli::EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Explore scenes and write compressed categorical semantic maps (the training data).
    Generate {
        /// Scenes: a scene folder, a .semantic.glb, or a dataset root (default: procedural houses).
        #[arg(long, value_name = "PATH", help_heading = cli::INPUT)]
        scenes: Option<PathBuf>,
        /// Procedural houses to generate when --scenes is not given.
        #[arg(long, value_name = "N", default_value_t = 20, help_heading = cli::INPUT)]
        houses: usize,
        /// Storeys of every procedural house, 1 to 3 (default: each house's own, 49 % one, 48.5 %
        /// two, 2.5 % three, as new US single-family homes).
        #[arg(long, value_name = "N", value_parser = cli::parse_storeys, conflicts_with = "scenes", help_heading = cli::INPUT)]
        storeys: Option<usize>,
        /// JSON file with a full generation config (fields as in manifest.json `config`).
        #[arg(long, value_name = "FILE", help_heading = cli::INPUT)]
        config: Option<PathBuf>,
        #[arg(long, value_name = "N", help_heading = cli::SIZE)]
        episodes_per_scene: Option<usize>,
        /// Steps per episode (default 500).
        #[arg(long, value_name = "N", help_heading = cli::SIZE)]
        steps: Option<usize>,
        /// Map side in cells (default 960 = 48 m at 5 cm).
        #[arg(long, value_name = "CELLS", help_heading = cli::SIZE)]
        map_size: Option<usize>,
        #[arg(long, help_heading = cli::SIZE)]
        seed: Option<u64>,
        /// Do part K of N (scenes i with i % N == K), e.g. `--shard 3/16` in a job array.
        #[arg(long, value_name = "K/N", value_parser = parse_part, help_heading = cli::SIZE)]
        shard: Option<(usize, usize)>,
        /// Output dataset folder (rerun the same command to resume).
        #[arg(long, value_name = "DIR", help_heading = cli::OUTPUT)]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Check every record's checksum and decode it.
    Verify { dir: PathBuf },
    /// Write one sample's maps as safetensors, for other tools: `obstacle`, `explored` `[M, M]`,
    /// `semantic` `[N, M, M]` (the input snapshot) and `ground_truth` `[N, M, M]`, all U8
    /// confidences ×255, with metadata `scene`, `step`, `categories` (JSON list).
    Sample {
        dir: PathBuf,
        /// Episode record (index into the manifest's episodes).
        #[arg(long, value_name = "E", help_heading = cli::INPUT)]
        episode: usize,
        /// Input snapshot of that episode (0 = the first).
        #[arg(long, value_name = "K", help_heading = cli::INPUT)]
        snapshot: usize,
        #[arg(long, value_name = "FILE", help_heading = cli::OUTPUT)]
        out: PathBuf,
    },
    /// Summarise a dataset: per storey and episode, the area explored, the floor coverage and the
    /// categories on the final maps and in the ground truth; then the totals.
    Info {
        dir: PathBuf,
        /// Print one JSON document (`storeys`, `episodes`, `totals`) instead of tables.
        #[arg(long, help_heading = cli::OUTPUT)]
        json: bool,
    },
    /// Draw a sample (map, trajectory) or an episode's snapshot strip as PNG.
    Render {
        dir: PathBuf,
        /// Global sample index (input snapshots in manifest order).
        #[arg(long, value_name = "I", conflicts_with = "episode", help_heading = cli::INPUT)]
        sample: Option<usize>,
        /// Episode index: all its snapshots side by side, plus the ground truth, cropped to the house.
        #[arg(long, value_name = "E", help_heading = cli::INPUT)]
        episode: Option<usize>,
        /// The PNG to write.
        #[arg(long, value_name = "FILE", help_heading = cli::OUTPUT)]
        png: PathBuf,
    },
    /// Join part folders made with --shard K/N into one dataset.
    Merge {
        /// The merged dataset folder (written only once every part checks out).
        #[arg(long, value_name = "DIR", help_heading = cli::OUTPUT)]
        out: PathBuf,
        parts: Vec<PathBuf>,
    },
    /// Embed category names with a text encoder into an embedding table (safetensors).
    Embed {
        #[arg(long, value_enum, help_heading = cli::METHOD)]
        encoder: Encoder,
        /// Weights folder: model.safetensors + config.json + tokenizer (vocab.txt / tokenizer.json /
        /// bpe_simple_vocab_16e6.txt.gz).
        #[arg(long, value_name = "DIR", help_heading = cli::METHOD)]
        weights: PathBuf,
        /// Text file with one name per line (`#` comments allowed).
        #[arg(long, value_name = "FILE", conflicts_with = "vocab", help_heading = cli::INPUT)]
        names: Option<PathBuf>,
        /// A vocabulary: `hm3dsem-ovexp92` (embedded) or a vocabulary JSON path; embeds every
        /// category, `other`, every goal-split name and the ObjectNav goals' raw names. (Unlike the
        /// other subcommands' `--vocab FILE`, a name is accepted here: the names are the input.)
        #[arg(long, value_name = "NAME|FILE", help_heading = cli::INPUT)]
        vocab: Option<String>,
        /// With --vocab: embed the vocabulary's raw names instead (every raw name of its
        /// categories and unseen split, as the procedural houses name their instances), for
        /// open-vocabulary test maps.
        #[arg(long, requires = "vocab", help_heading = cli::INPUT)]
        raw_names: bool,
        /// Prompt template; `{}` is replaced by the name (`_` read as a space).
        #[arg(long, default_value = "{}", help_heading = cli::METHOD)]
        prompt: String,
        /// The embedding table to write (safetensors).
        #[arg(long, value_name = "FILE", help_heading = cli::OUTPUT)]
        out: PathBuf,
    },
    /// Generate procedural HM3DSem-style houses in HM3DSem format.
    Synth {
        /// Number of houses.
        #[arg(long, default_value_t = 10, help_heading = cli::SIZE)]
        count: usize,
        /// Seed; the same seed gives byte-identical files.
        #[arg(long, default_value_t = 0, help_heading = cli::SIZE)]
        seed: u64,
        /// Storeys of every house, 1 to 3 (default: each house's own, 49 % one, 48.5 % two,
        /// 2.5 % three, as new US single-family homes).
        #[arg(long, value_name = "N", value_parser = cli::parse_storeys, help_heading = cli::SIZE)]
        storeys: Option<usize>,
        /// Output dataset root (houses go to <out>/{train,val}/NNNNN-<id>/).
        #[arg(long, value_name = "DIR", help_heading = cli::OUTPUT)]
        out: PathBuf,
        #[command(flatten)]
        common: Common,
    },
    /// Summarise scenes: objects per category and region, bounds, floor area, unknown colours.
    Inspect {
        /// A scene folder, a .semantic.glb file, or a dataset root with train/val/minival folders.
        path: PathBuf,
        /// Also write a top-down render with a legend (one file per scene: <stem>-<id>.png if several).
        #[arg(long, value_name = "FILE", help_heading = cli::OUTPUT)]
        png: Option<PathBuf>,
        /// Print JSON lines instead of text.
        #[arg(long, help_heading = cli::OUTPUT)]
        json: bool,
        /// Voxel edge in metres.
        #[arg(long, value_name = "M", default_value_t = 0.05, help_heading = cli::SIZE)]
        voxel_size: f32,
        #[command(flatten)]
        common: Common,
    },
}

fn main() -> ExitCode {
    ovexp::io::tune_allocator();
    cli::exit_code("ovexp-data", run(cli::parse::<Cli>()))
}

fn parse_part(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s.split_once('/').ok_or("expected K/N, e.g. 0/4")?;
    let (k, n): (usize, usize) = (k.parse().map_err(|_| "K is not a number")?, n.parse().map_err(|_| "N is not a number")?);
    if n == 0 || k >= n {
        return Err(format!("need 0 <= K < N, got {k}/{n}"));
    }
    Ok((k, n))
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Generate { scenes, houses, storeys, config, episodes_per_scene, steps, map_size, seed, shard, out, common } => {
            let vocab = common.setup()?;
            let mut cfg: GenerateConfig = match &config {
                Some(p) => serde_json::from_str(&std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?)
                    .with_context(|| format!("{}: not a valid generation config", p.display()))?,
                None => GenerateConfig::default(),
            };
            if let Some(e) = episodes_per_scene {
                cfg.episodes_per_scene = e;
            }
            if let Some(s) = seed {
                cfg.seed = s;
            }
            if let Some(s) = steps {
                cfg.steps = s;
                cfg.inputs_until = cfg.inputs_until.min(s / 2);
            }
            if let Some(m) = map_size {
                cfg.map.size = m;
            }
            let job = GenerateJob { config: cfg, scenes, houses, storeys, out: out.clone(), part: shard, progress: true };
            let r = ovexp::factory::generate(&job, &vocab)?;
            let s = &r.summary;
            eprintln!(
                "generate: scenes {} ok / {} failed, {} episodes ({} run, {} resumed), {} maps ({} snapshots skipped), {:.1} MB, {:.1} s, {:.0} steps/s → {}",
                s.scenes_ok,
                s.scenes_failed,
                s.episodes,
                r.episodes_run,
                r.episodes_resumed,
                s.maps,
                s.skipped_snapshots,
                s.bytes as f64 / 1e6,
                r.seconds,
                r.steps_simulated as f64 / r.seconds.max(1e-9),
                out.display()
            );
            for (id, e) in &r.failed {
                eprintln!("generate: scene {id} failed: {e}");
            }
            if !r.failed.is_empty() {
                bail!("{} of {} scenes failed (listed above); fix or remove them and rerun the same command to resume", r.failed.len(), s.scenes_ok + s.scenes_failed);
            }
            Ok(())
        }
        Command::Embed { encoder, weights, names, vocab, raw_names, prompt, out } => {
            let list: Vec<String> = match (names, vocab) {
                (Some(p), _) => std::fs::read_to_string(&p)
                    .with_context(|| format!("reading {}", p.display()))?
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with('#'))
                    .map(String::from)
                    .collect(),
                (None, Some(v)) => {
                    let voc = if v == Vocabulary::embedded().name() { Vocabulary::embedded().clone() } else { Vocabulary::load(Path::new(&v))? };
                    if raw_names { ovexp::embed::vocabulary_raw_names(&voc) } else { ovexp::embed::vocabulary_names(&voc) }
                }
                (None, None) => bail!("give --names FILE or --vocab NAME"),
            };
            let kind = encoder.into();
            let command: Vec<String> = std::iter::once("ovexp-data".to_string()).chain(std::env::args().skip(1)).collect();
            let t0 = std::time::Instant::now();
            let table = ovexp::embed::build_table(kind, &weights, &list, &prompt, &command.join(" "))?;
            table.save(&out)?;
            eprintln!(
                "embed: {} names × {} dims with {} (weights sha256 {}) in {:.2} s → {}",
                table.names.len(),
                table.dim,
                table.encoder,
                &table.weights_sha256[..12],
                t0.elapsed().as_secs_f64(),
                out.display()
            );
            Ok(())
        }
        Command::Sample { dir, episode, snapshot, out } => {
            let d = Dataset::open(&dir)?;
            let bytes = ovexp::store::dataset::sample_safetensors(&d, episode, snapshot)?;
            ovexp::io::write_atomic(&out, &bytes)?;
            println!("sample: episode {episode} snapshot {snapshot} → {}", out.display());
            Ok(())
        }
        Command::Verify { dir } => {
            let d = Dataset::open(&dir)?;
            let n = d.verify()?;
            if d.has_checksums() {
                println!(
                    "verify: every file matches {}; {n} records, {} maps, all CRCs and decodes ok ({})",
                    ovexp::store::dataset::CHECKSUMS,
                    d.manifest.summary.maps,
                    dir.display()
                );
            } else {
                println!(
                    "verify: {n} records, {} maps, all CRCs and decodes ok ({}); no {} (a dataset from before it existed): files other than the shards were not checked",
                    d.manifest.summary.maps,
                    dir.display(),
                    ovexp::store::dataset::CHECKSUMS
                );
            }
            Ok(())
        }
        Command::Info { dir, json } => {
            let info = ovexp::store::info::dataset_info(&dir)?;
            if json {
                println!("{}", serde_json::to_string_pretty(&info)?);
            } else {
                print!("{info}");
            }
            Ok(())
        }
        Command::Render { dir, sample, episode, png } => {
            let d = Dataset::open(&dir)?;
            let names = &d.manifest.vocab.categories;
            match (sample, episode) {
                (Some(i), _) => {
                    let samples = d.samples(None);
                    let s = *samples.get(i).with_context(|| format!("sample {i} does not exist ({} samples)", samples.len()))?;
                    let maps = d.read_episode(s.episode)?;
                    let step = maps.steps[s.snapshot] as usize;
                    let e = &d.manifest.episodes[s.episode];
                    let title = format!("{} episode {} step {}", e.scene, e.episode, step);
                    let panels = [(&maps.snapshots[s.snapshot], format!("step {step}"), step)];
                    let panels: Vec<_> = panels.iter().map(|(m, l, u)| (*m, l.as_str(), *u)).collect();
                    ovexp::inspect::render_maps(&panels, &maps.trajectory, names, &title, &png)?;
                }
                (None, Some(i)) => {
                    let maps = d.read_episode(i)?;
                    let e = &d.manifest.episodes[i];
                    ovexp::inspect::render_episode(&maps, names, &format!("{} episode {}", e.scene, e.episode), &png)?;
                }
                (None, None) => bail!("give --sample I or --episode E"),
            }
            eprintln!("wrote {}", png.display());
            Ok(())
        }
        Command::Merge { out, parts } => {
            let s = ovexp::factory::merge(&parts, &out)?;
            eprintln!("merge: {} scenes, {} episodes, {} maps → {}", s.scenes_ok + s.scenes_failed, s.episodes, s.maps, out.display());
            Ok(())
        }
        Command::Synth { count, seed, storeys, out, common } => {
            let vocab = common.setup()?;
            let t0 = std::time::Instant::now();
            let cfg = ovexp::synth::SynthConfig { count, seed, out: out.clone(), storeys };
            let s = ovexp::synth::run(&cfg, &vocab)?;
            eprintln!(
                "synth: {} houses, {} instances, {} distinct categories, {:.1} MB in {:.1} s → {}",
                s.houses,
                s.instances,
                s.categories,
                s.bytes as f64 / 1e6,
                t0.elapsed().as_secs_f64(),
                out.display()
            );
            Ok(())
        }
        Command::Inspect { path, png, json, voxel_size, common } => {
            let vocab = common.setup()?;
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
                bail!("{failed} of {} scenes failed to load (listed above)", sources.len());
            }
            Ok(())
        }
    }
}

fn per_scene_path(p: &Path, id: &str) -> PathBuf {
    let stem = p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scene".into());
    p.with_file_name(format!("{stem}-{id}.png"))
}
