//! What the three binaries (`ovexp-data`, `ovexp-train`, `ovexp-eval`) share on the command
//! line: the options every stage takes ([`Common`]: `--threads`, `--vocab`), the closed-loop
//! detector's ([`DetectorArgs`]: `ovexp-eval checkpoints` and `episode`), the value enums
//! ([`Policy`], [`Encoder`], [`Device`]), the help headings, and the one exit-code table
//! ([`EXIT_CODES`]) with the function that maps a run's outcome onto it ([`exit_code`]).

use std::path::PathBuf;
use std::process::ExitCode;

use crate::vocab::Vocabulary;
use crate::{Error, Result};

/// The exit codes of every binary, shown after each binary's `--help`.
pub const EXIT_CODES: &str = "\
Exit codes (the same for ovexp-data, ovexp-train and ovexp-eval):
  0  success
  1  the run failed: a bad input file, a bad config value, missing weights, I/O; the message
     names the file or value at fault and says how to fix it
  2  usage: the command line itself is wrong (an unknown flag, a bad value such as
     --threads 0), caught before anything runs";

/// Exit code 1: the run failed ([`EXIT_CODES`]).
pub const EXIT_FAILED: u8 = 1;
/// Exit code 2: the command line is wrong ([`EXIT_CODES`]; clap exits with it by itself).
pub const EXIT_USAGE: u8 = 2;

/// Help heading of the options that say what to run on (runs, data, scenes, episodes).
pub const INPUT: &str = "Input";
/// Help heading of the options that say how much to run (episodes, cases, steps).
pub const SIZE: &str = "Size";
/// Help heading of the options that say where outputs go and what is printed.
pub const OUTPUT: &str = "Output";
/// Help heading of the options that decide a method's behaviour (policy, λ, seed).
pub const METHOD: &str = "Method";
/// Help heading of [`Common`]'s options.
pub const COMMON: &str = "Common";

/// The options every stage takes, flattened into each subcommand that uses them.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct Common {
    /// Worker threads, at least 1 (default: all cores). Results do not depend on it.
    #[arg(long, value_name = "T", value_parser = parse_threads, help_heading = COMMON)]
    pub threads: Option<usize>,
    /// Vocabulary JSON (default: the embedded hm3dsem-ovexp92). A dataset records its
    /// vocabulary's hash: give the one it was generated with.
    #[arg(long, value_name = "FILE", help_heading = COMMON)]
    pub vocab: Option<PathBuf>,
}

impl Common {
    /// Sets up the global thread pool (with `--threads`) and loads the vocabulary.
    pub fn setup(&self) -> Result<Vocabulary> {
        self.set_threads()?;
        self.load_vocab()
    }

    /// Sizes rayon's global pool to `--threads` (nothing without it: all cores).
    pub fn set_threads(&self) -> Result<()> {
        if let Some(t) = self.threads {
            rayon::ThreadPoolBuilder::new().num_threads(t).build_global().map_err(|e| Error::Runtime(format!("setting up a pool of {t} threads: {e}")))?;
        }
        Ok(())
    }

    /// The vocabulary of `--vocab`, or the embedded one.
    pub fn load_vocab(&self) -> Result<Vocabulary> {
        match &self.vocab {
            Some(p) => Vocabulary::load(p),
            None => Ok(Vocabulary::embedded().clone()),
        }
    }
}

/// The closed-loop detector (`ovexp-eval checkpoints`, `ovexp-eval episode`; a study's
/// `[settings.detector]`): the oracle unless a rate is given ([`crate::eval::detector`]).
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct DetectorArgs {
    /// Per frame and object instance in view: the probability that the detector misses it (its
    /// hits carry no class, on the map and for the goal). 0 with --detector-false-rate 0: the
    /// oracle detector, an upper bound.
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = parse_rate, help_heading = METHOD)]
    pub detector_miss_rate: f32,
    /// Per frame and object instance in view whose category has a confusable partner (the
    /// nearest category name by MiniLM embedding, datasets/vocab/confusable.tsv): the
    /// probability that it is labelled as the partner (a chair seen as a sofa).
    #[arg(long, value_name = "P", default_value_t = 0.0, value_parser = parse_rate, help_heading = METHOD)]
    pub detector_false_rate: f32,
}

impl DetectorArgs {
    /// The detector these flags describe.
    pub fn config(self) -> crate::eval::detector::DetectorConfig {
        crate::eval::detector::DetectorConfig { miss_rate: self.detector_miss_rate, false_rate: self.detector_false_rate }
    }
}

/// The maps the checkpoints read at test time (`ovexp-eval checkpoints`; a study's
/// `settings.test_maps` and `[settings.feature_noise]`; [`crate::eval::openvocab`]).
#[derive(Debug, Clone, clap::Args)]
pub struct TestMapArgs {
    /// Test maps, each a row per checkpoint: language (Eq. 1 of the training categories, what
    /// the checkpoints trained on), open-vocabulary (Eq. 2 of a dense-feature sensor: every
    /// instance by its raw name), open-vocabulary-noisy (the same with the modality-gap model).
    #[arg(long, value_name = "MAPS", value_delimiter = ',', default_value = "language", value_parser = crate::eval::openvocab::TestMaps::parse, help_heading = METHOD)]
    pub test_maps: Vec<crate::eval::openvocab::TestMaps>,
    /// open-vocabulary-noisy: the cosine between a pixel's feature and its name's text
    /// embedding (CLIP's image–text cosine: about 0.3).
    #[arg(long, value_name = "COS", default_value_t = crate::eval::openvocab::FeatureNoise::default().cosine, help_heading = METHOD)]
    pub feature_noise_cosine: f32,
    /// open-vocabulary-noisy: per frame, the probability that an instance in view carries no
    /// feature.
    #[arg(long, value_name = "P", default_value_t = crate::eval::openvocab::FeatureNoise::default().dropout, value_parser = parse_rate, help_heading = METHOD)]
    pub feature_noise_dropout: f32,
}

impl TestMapArgs {
    /// The test maps and noise model these flags describe.
    pub fn settings(&self) -> (Vec<crate::eval::openvocab::TestMaps>, crate::eval::openvocab::FeatureNoise) {
        let noise = crate::eval::openvocab::FeatureNoise { cosine: self.feature_noise_cosine, dropout: self.feature_noise_dropout, ..Default::default() };
        (self.test_maps.clone(), noise)
    }
}

/// A detector rate: a probability in [0, 1].
pub fn parse_rate(s: &str) -> std::result::Result<f32, String> {
    match s.parse::<f32>() {
        Ok(p) if p.is_finite() && (0.0..=1.0).contains(&p) => Ok(p),
        Ok(p) => Err(format!("{p} is not a probability: give a per-frame rate in [0, 1], e.g. 0.3 (0: the oracle's)")),
        Err(_) => Err(format!("{s:?} is not a number: give a per-frame rate in [0, 1], e.g. 0.3")),
    }
}

/// `--threads`: a whole number of at least 1.
pub fn parse_threads(s: &str) -> std::result::Result<usize, String> {
    match s.parse::<usize>() {
        Ok(0) => Err("--threads must be at least 1 (leave it out to use all cores)".into()),
        Ok(t) => Ok(t),
        Err(_) => Err(format!("{s:?} is not a whole number of threads")),
    }
}

/// `--storeys`: a procedural house's storey count, 1 to [`crate::synth::MAX_STOREYS`].
pub fn parse_storeys(s: &str) -> std::result::Result<usize, String> {
    let max = crate::synth::MAX_STOREYS;
    match s.parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        Ok(n) => Err(format!("a house has 1 to {max} storeys, not {n}")),
        Err(_) => Err(format!("{s:?} is not a whole number of storeys")),
    }
}

/// A goal policy that needs no checkpoint (`--policy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Policy {
    /// Frontier-based exploration: the nearest frontier.
    Fbe,
    /// A random reachable unexplored cell.
    Random,
    /// The co-occurrence prior of objects and room types.
    Cooccurrence,
    /// Eq. 6 on the goal's true cells (an upper bound).
    #[value(name = "ground_truth")]
    GroundTruth,
}

impl Policy {
    /// The policy's name in eval tables and `result.json`.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Fbe => "fbe",
            Policy::Random => "random",
            Policy::Cooccurrence => "cooccurrence",
            Policy::GroundTruth => "ground_truth",
        }
    }
}

/// A text encoder (`--encoder`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Encoder {
    /// all-MiniLM-L6-v2 (384-d).
    Minilm,
    /// CLIP ViT-B/32 text tower (512-d).
    Clip,
}

impl From<Encoder> for crate::embed::EncoderKind {
    fn from(e: Encoder) -> Self {
        match e {
            Encoder::Minilm => crate::embed::EncoderKind::MiniLm,
            Encoder::Clip => crate::embed::EncoderKind::Clip,
        }
    }
}

/// A burn backend for training (`--device`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Device {
    /// burn's pure-Rust CPU backend.
    #[value(alias = "cpu")]
    Flex,
    /// burn-ndarray (CPU).
    Ndarray,
    /// The GPU through wgpu (a build with `--features wgpu`).
    #[value(alias = "gpu")]
    Wgpu,
}

impl Device {
    /// The backend's name as [`crate::train::pick_device`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            Device::Flex => "flex",
            Device::Ndarray => "ndarray",
            Device::Wgpu => "wgpu",
        }
    }
}

/// Parses a binary's command line, with [`EXIT_CODES`] after the help of every subcommand too
/// (not only the top-level `--help`). A usage error exits with 2, as `Parser::parse` does.
pub fn parse<T: clap::Parser>() -> T {
    let matches = T::command().mut_subcommands(|c| c.after_help(EXIT_CODES)).get_matches();
    T::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
}

/// The exit code of a run ([`EXIT_CODES`]): 0, or 1 with the error (and its causes) printed as
/// `BIN: error: …`. Usage errors never get here: clap exits with 2 while parsing.
pub fn exit_code(bin: &str, outcome: anyhow::Result<()>) -> ExitCode {
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{bin}: error: {e:#}");
            ExitCode::from(EXIT_FAILED)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn threads_must_be_a_whole_number_of_at_least_one() {
        assert_eq!(parse_threads("3"), Ok(3));
        assert!(parse_threads("0").unwrap_err().contains("at least 1"));
        assert!(parse_threads("-1").is_err() && parse_threads("two").is_err());
    }

    #[test]
    fn detector_rates_must_be_probabilities() {
        assert_eq!((parse_rate("0"), parse_rate("0.3"), parse_rate("1")), (Ok(0.0), Ok(0.3), Ok(1.0)));
        for bad in ["1.5", "-0.1", "NaN", "inf"] {
            assert!(parse_rate(bad).unwrap_err().contains("[0, 1]"), "{bad}");
        }
        assert!(parse_rate("lots").unwrap_err().contains("not a number"));
        assert!(DetectorArgs::default().config().is_oracle());
    }

    #[test]
    fn storeys_must_be_one_to_three() {
        assert_eq!((parse_storeys("1"), parse_storeys("3")), (Ok(1), Ok(3)));
        assert!(parse_storeys("4").unwrap_err().contains("1 to 3"));
        assert!(parse_storeys("0").is_err() && parse_storeys("two").is_err());
    }

    #[test]
    fn the_value_enums_name_what_the_library_reads() {
        use clap::ValueEnum;
        let names = |v: &[Policy]| v.iter().map(|p| p.to_possible_value().unwrap().get_name().to_string()).collect::<Vec<_>>();
        assert_eq!(names(Policy::value_variants()), ["fbe", "random", "cooccurrence", "ground_truth"]);
        assert!(Policy::value_variants().iter().all(|p| p.to_possible_value().unwrap().get_name() == p.name()));
        assert!(Device::value_variants().iter().all(|d| crate::train::pick_device(d.name()).is_ok() || *d == Device::Wgpu));
        assert_eq!(Device::from_str("cpu", false), Ok(Device::Flex));
    }

    #[test]
    fn the_exit_code_table_lists_each_code_once() {
        for code in ["0  success", "1  the run failed", "2  usage"] {
            assert_eq!(EXIT_CODES.matches(code).count(), 1, "{code}");
        }
        assert_eq!((EXIT_FAILED, EXIT_USAGE), (1, 2));
    }
}
