//! `ovexp-eval study STUDY.toml`: what an evaluation scores and with which settings — the
//! methods in table order ([`MethodName`] in the file, [`Method`] once the checkpoints are
//! known), the settings every method runs with ([`Settings`], the paper's by default) and the
//! study file that names them with the runs, data and sizes ([`Study`]). `ovexp-eval
//! checkpoints` is the study with [`DEFAULT_METHODS`] and default [`Settings`]. Examples:
//! `docs/studies/*.toml`.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::detector::DetectorConfig;
use super::nav::NavConfig;
use super::openvocab::{FeatureNoise, TestMaps};
use super::rooms::RoomKnowledge;
use crate::{Error, Result};

/// How many of a Habitat file's episodes to run: `episodes` when given, [`QUICK_EPISODES`]
/// per goal split with `--quick`, else every one (as Habitat's own evaluation).
pub fn habitat_sample(episodes: Option<usize>, quick: bool) -> Option<usize> {
    episodes.or(quick.then_some(2 * QUICK_EPISODES))
}

/// Closed-loop episodes per goal split (seen, unseen) without `--quick`.
pub const EPISODES: usize = 100;
/// Offline (map, goal) cases per goal split without `--quick`.
pub const OFFLINE_CASES: usize = 500;
/// Episodes per goal split of a quick look (`--quick`, the quick start's).
pub const QUICK_EPISODES: usize = 8;
/// Offline cases per goal split of a quick look (`--quick`).
pub const QUICK_OFFLINE_CASES: usize = 100;
/// Episode renders (PNG) written for the last checkpoint.
pub const RENDERS: usize = 4;

/// Episodes and offline cases per goal split: those given, else the quick look's with `quick`,
/// else the full run's.
pub fn sizes(episodes: Option<usize>, offline_cases: Option<usize>, quick: bool) -> (usize, usize) {
    let (e, c) = if quick { (QUICK_EPISODES, QUICK_OFFLINE_CASES) } else { (EPISODES, OFFLINE_CASES) };
    (episodes.unwrap_or(e), offline_cases.unwrap_or(c))
}

/// A method as a study file names it (`methods = [...]`); FBE is not named: it is always scored
/// first, since every comparison is paired with it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum MethodName {
    /// A uniformly random reachable unexplored cell.
    Random,
    /// The co-occurrence prior of objects and room types ([`super::prior`]).
    Cooccurrence,
    /// Eq. 6 on the goal's true cells: the most a prediction can gain.
    GroundTruth,
    /// The room oracle knowing every room's type ([`super::rooms`]; procedural houses only).
    RoomOracleAll,
    /// The room oracle knowing the types of the rooms already entered.
    RoomOracleEntered,
    /// The room oracle knowing the rooms entered and what lies behind their doors.
    RoomOracleDoors,
    /// Every checkpoint of the study's runs, in order.
    Checkpoints,
}

impl MethodName {
    /// Every name, in the order the help lists them.
    pub const EVERY: [MethodName; 7] = [
        MethodName::Random,
        MethodName::Cooccurrence,
        MethodName::GroundTruth,
        MethodName::RoomOracleAll,
        MethodName::RoomOracleEntered,
        MethodName::RoomOracleDoors,
        MethodName::Checkpoints,
    ];

    /// The name a study file gives the method.
    pub fn name(self) -> &'static str {
        match self {
            MethodName::Random => "random",
            MethodName::Cooccurrence => "cooccurrence",
            MethodName::GroundTruth => "ground_truth",
            MethodName::RoomOracleAll => "room_oracle_all",
            MethodName::RoomOracleEntered => "room_oracle_entered",
            MethodName::RoomOracleDoors => "room_oracle_doors",
            MethodName::Checkpoints => "checkpoints",
        }
    }
}

impl TryFrom<String> for MethodName {
    type Error = String;

    fn try_from(s: String) -> std::result::Result<Self, String> {
        if let Some(m) = MethodName::EVERY.into_iter().find(|m| m.name() == s) {
            return Ok(m);
        }
        if s == "fbe" {
            return Err("\"fbe\" is always scored first (every comparison is paired with it): leave it out of methods".into());
        }
        let names: Vec<&str> = MethodName::EVERY.iter().map(|m| m.name()).collect();
        Err(format!("unknown method {s:?} in methods: give any of {}", names.join(", ")))
    }
}

/// What `ovexp-eval checkpoints` scores after FBE: the baselines, the ground truth, then every
/// checkpoint.
pub const DEFAULT_METHODS: [MethodName; 4] = [MethodName::Random, MethodName::Cooccurrence, MethodName::GroundTruth, MethodName::Checkpoints];

/// What one group of table rows (one per goal split) scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Frontier-based exploration, the reference every other method is paired with.
    Fbe,
    Random,
    Cooccurrence,
    GroundTruth,
    RoomOracle(RoomKnowledge),
    /// The checkpoint at this index of the evaluation's checkpoints, on these test maps.
    Checkpoint(usize, TestMaps),
}

impl Method {
    /// The methods to score, in table order: FBE, then `names` with `checkpoints` expanded to
    /// each of the `checkpoints` checkpoints on each of `test_maps`.
    pub fn list(names: &[MethodName], checkpoints: usize, test_maps: &[TestMaps]) -> Vec<Method> {
        let mut out = vec![Method::Fbe];
        for name in names {
            match name {
                MethodName::Random => out.push(Method::Random),
                MethodName::Cooccurrence => out.push(Method::Cooccurrence),
                MethodName::GroundTruth => out.push(Method::GroundTruth),
                MethodName::RoomOracleAll => out.push(Method::RoomOracle(RoomKnowledge::All)),
                MethodName::RoomOracleEntered => out.push(Method::RoomOracle(RoomKnowledge::Entered)),
                MethodName::RoomOracleDoors => out.push(Method::RoomOracle(RoomKnowledge::Doors)),
                MethodName::Checkpoints => out.extend((0..checkpoints).flat_map(|ci| test_maps.iter().map(move |&t| Method::Checkpoint(ci, t)))),
            }
        }
        out
    }

    /// Whether the method needs the houses' room layouts (the room oracles).
    pub fn needs_rooms(self) -> bool {
        matches!(self, Method::RoomOracle(_))
    }

    /// Whether the method reads open-vocabulary feature maps (which only the closed-loop agent
    /// makes).
    pub fn reads_feature_maps(self) -> bool {
        matches!(self, Method::Checkpoint(_, t) if t.is_open_vocabulary())
    }
}

/// The settings every method of an evaluation runs with (a study's `[settings]`). The defaults
/// are the paper's, as `ovexp-eval checkpoints` uses them.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    /// Eq. 6's distance scale λ (m): long-term goals maximise `P · exp(−d / λ)` (PEANUT's
    /// 5 m; the paper gives no value).
    pub lambda: f32,
    /// Steps between long-term goals, every policy alike (PEANUT's `update_goal_freq` and the
    /// map factory's explorer: 10).
    pub goal_every: usize,
    /// Steps per episode (ObjectNav HM3D's limit: 500).
    pub max_steps: usize,
    /// Side (m) of the window around the agent whose unexplored cells offline AP ranks, the
    /// same for every method; `None`: the largest window any of the checkpoints reads. Chance
    /// AP0 and ×AP0 depend on it: compare AP only at one window.
    pub ap_window: Option<f32>,
    /// Offline cases only where the goal is not on the input map yet (in closed loop the
    /// detector would already have it); unseen-split goals never are.
    pub goals_not_in_view: bool,
    /// Test-time views each checkpoint query averages ([`super::policy::TTA_VIEWS`]: 1 none,
    /// 4 the flips, 8 flips and quarter turns); costs as many model passes.
    pub tta: usize,
    /// The closed-loop detector (`[settings.detector]`: `miss_rate`, `false_rate`; default the
    /// oracle, an upper bound): what class the camera's hits carry for every policy's map and
    /// goal detector ([`super::detector`]). Offline metrics do not depend on it.
    pub detector: DetectorConfig,
    /// The maps each checkpoint reads at test time, each a row of its own
    /// ([`super::openvocab::TestMaps`]: `language`, the default and what they trained on;
    /// `open-vocabulary`, Eq. 2 of raw-name features; `open-vocabulary-noisy`, the same with
    /// `feature_noise`). A name or a list. FBE and the oracles do not read semantic maps.
    #[serde(deserialize_with = "one_or_many")]
    pub test_maps: Vec<TestMaps>,
    /// The modality-gap model of `open-vocabulary-noisy` (`[settings.feature_noise]`:
    /// `cosine`, `dropout`, `variants`; [`super::openvocab::FeatureNoise`]).
    pub feature_noise: FeatureNoise,
}

/// A name or a list of names.
fn one_or_many<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Vec<TestMaps>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(String),
        Many(Vec<String>),
    }
    let names = match OneOrMany::deserialize(d)? {
        OneOrMany::One(s) => vec![s],
        OneOrMany::Many(v) => v,
    };
    names.iter().map(|n| TestMaps::parse(n).map_err(serde::de::Error::custom)).collect()
}

impl Default for Settings {
    fn default() -> Self {
        let nav = NavConfig::default();
        Settings {
            lambda: nav.lambda,
            goal_every: nav.explore.goal_every,
            max_steps: nav.max_steps,
            ap_window: None,
            goals_not_in_view: false,
            tta: 1,
            detector: DetectorConfig::ORACLE,
            test_maps: vec![TestMaps::Language],
            feature_noise: FeatureNoise::default(),
        }
    }
}

impl Settings {
    /// Checks every value, naming the key (`settings.tta`) and what to give instead.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.lambda.is_finite() && self.lambda > 0.0) {
            return Err(format!("settings.lambda = {}: Eq. 6's distance scale must be a number of metres > 0 (PEANUT: 5.0)", self.lambda));
        }
        if self.goal_every == 0 {
            return Err("settings.goal_every = 0: give the steps between long-term goals, at least 1 (PEANUT: 10)".into());
        }
        if self.max_steps == 0 {
            return Err("settings.max_steps = 0: give the steps per episode, at least 1 (ObjectNav: 500)".into());
        }
        if let Some(m) = self.ap_window.filter(|m| !(m.is_finite() && *m > 0.0)) {
            return Err(format!("settings.ap_window = {m}: give the window's side in metres (> 0, e.g. 4.8), or leave it out for the checkpoints' largest window"));
        }
        if !super::policy::TTA_VIEWS.contains(&self.tta) {
            return Err(format!("settings.tta = {}: give 1 (none), 4 (the flips) or 8 (flips and quarter turns)", self.tta));
        }
        if self.test_maps.is_empty() {
            return Err(format!("settings.test_maps = []: give at least one of {}", TestMaps::EVERY.map(TestMaps::name).join(", ")));
        }
        for (i, t) in self.test_maps.iter().enumerate() {
            if self.test_maps[..i].contains(t) {
                return Err(format!("settings.test_maps names {:?} twice: give each once", t.name()));
            }
        }
        self.feature_noise.validate()?;
        self.detector.validate()
    }

    /// The closed-loop settings: the defaults with these steps, λ and goal interval (the agent's
    /// map and explorer then follow the dataset: [`super::nav_for_dataset`]).
    pub fn nav(&self) -> NavConfig {
        let mut nav = NavConfig { max_steps: self.max_steps, lambda: self.lambda, ..Default::default() };
        nav.explore.goal_every = self.goal_every;
        nav
    }
}

/// A study file (`ovexp-eval study STUDY.toml`). Paths are relative to the working directory.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Study {
    /// Run folders (`ovexp-train fit --out`) or checkpoint files; they name the dataset and
    /// the AP window even when `methods` scores no checkpoint.
    pub runs: Vec<PathBuf>,
    /// Dataset whose scenes to use (default: the one the first run trained on).
    #[serde(default)]
    pub data: Option<PathBuf>,
    /// Scene split: `val`, or `train` to score trained scenes on purpose (labelled NOT HELD OUT).
    #[serde(default = "default_split")]
    pub split: String,
    /// Closed-loop episodes per goal split (default [`EPISODES`], or [`QUICK_EPISODES`] with `--quick`).
    #[serde(default)]
    pub episodes: Option<usize>,
    /// Offline cases per goal split (default [`OFFLINE_CASES`], or [`QUICK_OFFLINE_CASES`] with `--quick`).
    #[serde(default)]
    pub offline_cases: Option<usize>,
    #[serde(default)]
    pub seed: u64,
    /// Episode renders for the last checkpoint.
    #[serde(default = "default_renders")]
    pub renders: usize,
    /// Output folder (default: the first run folder; `--out` overrides it).
    #[serde(default)]
    pub out: Option<PathBuf>,
    /// Closed-loop episodes from a Habitat ObjectNav file instead of seeded ones (with `scenes`).
    #[serde(default)]
    pub habitat_episodes: Option<PathBuf>,
    /// The checkpoints' text-encoder weights, to embed goal names of `habitat_episodes` that
    /// are outside their embedding table (HM3D-OVON).
    #[serde(default)]
    pub encoder_weights: Option<PathBuf>,
    /// The HM3DSem scenes folder for `habitat_episodes`.
    #[serde(default)]
    pub scenes: Option<PathBuf>,
    /// Methods after FBE, in table order (default [`DEFAULT_METHODS`]).
    #[serde(default = "default_methods")]
    pub methods: Vec<MethodName>,
    #[serde(default)]
    pub settings: Settings,
}

fn default_split() -> String {
    "val".into()
}

fn default_renders() -> usize {
    RENDERS
}

fn default_methods() -> Vec<MethodName> {
    DEFAULT_METHODS.to_vec()
}

/// Where a study file's keys are described and what examples there are.
const HELP: &str = "the keys are described in docs/GUIDE.md (ovexp-eval study); docs/studies/*.toml are examples";

impl Study {
    /// Reads and checks a study file; errors name the file and the key at fault.
    pub fn load(path: &Path) -> Result<Study> {
        Study::parse(&crate::io::read_text(path)?, path)
    }

    /// Parses and checks study text; `path` names the file in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Study> {
        let study: Study = toml::from_str(text).map_err(|e| Error::format(path, format!("not a valid study: {}; {HELP}", e.to_string().trim_end())))?;
        study.validate().map_err(|msg| Error::format(path, msg))?;
        Ok(study)
    }

    /// Checks what can be checked without the runs and data, naming the key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if self.runs.is_empty() {
            return Err("runs = []: name at least one run folder or checkpoint file (they name the dataset and the AP window)".into());
        }
        if self.habitat_episodes.is_some() != self.scenes.is_some() {
            return Err("habitat_episodes and scenes go together: give both (the episode file and the HM3DSem scenes folder) or neither".into());
        }
        for (i, m) in self.methods.iter().enumerate() {
            if self.methods[..i].contains(m) {
                return Err(format!("methods lists {:?} twice: name each method once (FBE is always scored first)", m.name()));
            }
        }
        self.settings.validate()
    }

    /// The evaluation the study describes, with episodes and cases per [`sizes`] and `out`
    /// (`--out`) over the file's `out`, over the first run folder.
    pub fn job(&self, quick: bool, out: Option<PathBuf>) -> super::EvalJob {
        let (episodes, offline_cases) = sizes(self.episodes, self.offline_cases, quick);
        super::EvalJob {
            runs: self.runs.clone(),
            data: self.data.clone(),
            episodes,
            offline_cases,
            split: self.split.clone(),
            methods: self.methods.clone(),
            settings: self.settings.clone(),
            out: out.or_else(|| self.out.clone()).unwrap_or_else(|| super::default_out(&self.runs)),
            seed: self.seed,
            renders: self.renders,
            progress: true,
            encoder_weights: self.encoder_weights.clone(),
            habitat: self.habitat_episodes.clone().zip(self.scenes.clone()).map(|(file, scenes)| super::habitat::HabitatJob { file, scenes, sample: habitat_sample(self.episodes, quick) }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Study> {
        Study::parse(text, Path::new("s.toml"))
    }

    #[test]
    fn a_study_of_runs_only_is_the_checkpoints_command() {
        let s = parse("runs = [\"r\"]").unwrap();
        assert_eq!(s.methods, DEFAULT_METHODS);
        assert_eq!(s.settings, Settings::default());
        assert_eq!((s.split.as_str(), s.seed, s.renders, s.episodes, s.offline_cases), ("val", 0, RENDERS, None, None));
        let nav = s.settings.nav();
        assert_eq!(nav, NavConfig::default(), "the paper's settings are the closed-loop defaults");
        let job = s.job(false, None);
        assert_eq!((job.episodes, job.offline_cases, job.out.as_path()), (EPISODES, OFFLINE_CASES, Path::new("")));
        assert_eq!((s.job(true, None).episodes, s.job(true, None).offline_cases), (QUICK_EPISODES, QUICK_OFFLINE_CASES));
    }

    #[test]
    fn test_maps_take_a_name_or_a_list() {
        let one = parse("runs = [\"r\"]\n[settings]\ntest_maps = \"open-vocabulary\"").unwrap();
        assert_eq!(one.settings.test_maps, [TestMaps::OpenVocabulary]);
        let many = parse("runs = [\"r\"]\n[settings]\ntest_maps = [\"language\", \"open-vocabulary-noisy\"]\n[settings.feature_noise]\ncosine = 0.5").unwrap();
        assert_eq!(many.settings.test_maps, [TestMaps::Language, TestMaps::OpenVocabularyNoisy]);
        assert_eq!(many.settings.feature_noise, FeatureNoise { cosine: 0.5, ..FeatureNoise::default() });
    }

    #[test]
    fn quick_sizes_yield_to_the_ones_given() {
        assert_eq!(sizes(None, None, true), (8, 100));
        assert_eq!(sizes(Some(3), None, true), (3, 100));
        assert_eq!(sizes(None, Some(7), false), (100, 7));
        let s = parse("runs = [\"r\"]\nepisodes = 2").unwrap();
        assert_eq!(s.job(true, Some("o".into())).episodes, 2);
        assert_eq!(s.job(true, Some("o".into())).out, PathBuf::from("o"));
    }

    #[test]
    fn methods_expand_in_table_order_behind_fbe() {
        use MethodName::*;
        let lang = [TestMaps::Language];
        let m = Method::list(&[Random, RoomOracleAll, Checkpoints, GroundTruth], 2, &lang);
        assert_eq!(m, [Method::Fbe, Method::Random, Method::RoomOracle(RoomKnowledge::All), Method::Checkpoint(0, TestMaps::Language), Method::Checkpoint(1, TestMaps::Language), Method::GroundTruth]);
        assert_eq!(Method::list(&[], 3, &lang), [Method::Fbe]);
        let both = [TestMaps::Language, TestMaps::OpenVocabulary];
        assert_eq!(
            Method::list(&[Checkpoints], 2, &both),
            [Method::Fbe, Method::Checkpoint(0, TestMaps::Language), Method::Checkpoint(0, TestMaps::OpenVocabulary), Method::Checkpoint(1, TestMaps::Language), Method::Checkpoint(1, TestMaps::OpenVocabulary)]
        );
        assert!(m.iter().filter(|m| m.needs_rooms()).count() == 1);
        let all = parse(
            "runs = [\"r\"]\nmethods = [\"random\", \"cooccurrence\", \"ground_truth\", \"room_oracle_all\", \"room_oracle_entered\", \"room_oracle_doors\", \"checkpoints\"]",
        )
        .unwrap();
        let names: Vec<&str> = Method::list(&all.methods, 0, &[TestMaps::Language])
            .into_iter()
            .filter_map(|m| match m {
                Method::RoomOracle(k) => Some(k.method_name()),
                _ => None,
            })
            .collect();
        assert_eq!(names, ["room_oracle_all", "room_oracle_entered", "room_oracle_doors"], "the room oracles' row names");
    }

    #[test]
    fn errors_name_the_file_and_the_key_and_say_what_to_give() {
        let err = |text: &str| parse(text).unwrap_err().to_string();
        for (text, says) in [
            ("runs = [\"r\"]\nlambda = 5.0", vec!["s.toml", "lambda", "docs/studies"]),
            ("runs = [\"r\"]\n[settings]\ntta = 3", vec!["s.toml", "settings.tta = 3", "4 (the flips)"]),
            ("runs = [\"r\"]\n[settings]\ngoal_every = 0", vec!["settings.goal_every", "at least 1"]),
            ("runs = [\"r\"]\n[settings]\nlambda = -1.0", vec!["settings.lambda"]),
            ("runs = [\"r\"]\n[settings]\nap_window = 0.0", vec!["settings.ap_window"]),
            ("runs = [\"r\"]\n[settings]\nmax_steps = 0", vec!["settings.max_steps"]),
            ("runs = [\"r\"]\n[settings.detector]\nmiss_rate = 1.5", vec!["s.toml", "settings.detector.miss_rate", "[0, 1]"]),
            ("runs = [\"r\"]\n[settings.detector]\nfalse_rate = -0.1", vec!["settings.detector.false_rate", "--detector-false-rate"]),
            ("runs = [\"r\"]\n[settings.detector]\nmiss = 0.2", vec!["s.toml", "miss", "miss_rate"]),
            ("runs = [\"r\"]\n[settings]\ntaa = 4", vec!["taa", "tta"]),
            ("runs = [\"r\"]\nmethods = [\"fbe\"]", vec!["fbe", "always scored first", "methods"]),
            ("runs = [\"r\"]\nmethods = [\"oracle\"]", vec!["oracle", "ground_truth", "room_oracle_doors"]),
            ("runs = [\"r\"]\nmethods = [\"random\", \"random\"]", vec!["\"random\" twice"]),
            ("runs = []", vec!["runs = []"]),
            ("runs = [\"r\"]\n[settings]\ntest_maps = \"vision\"", vec!["s.toml", "vision", "open-vocabulary-noisy"]),
            ("runs = [\"r\"]\n[settings]\ntest_maps = []", vec!["settings.test_maps = []"]),
            ("runs = [\"r\"]\n[settings]\ntest_maps = [\"language\", \"language\"]", vec!["\"language\" twice"]),
            ("runs = [\"r\"]\n[settings.feature_noise]\ncosine = 0.0", vec!["settings.feature_noise.cosine", "(0, 1]"]),
            ("runs = [\"r\"]\n[settings.feature_noise]\ndropout = 1.0", vec!["settings.feature_noise.dropout"]),
            ("data = \"d\"", vec!["runs"]),
            ("runs = [\"r\"]\nscenes = \"s\"", vec!["habitat_episodes and scenes"]),
            ("runs = [\"r\"]\nepisodes = \"many\"", vec!["episodes"]),
        ] {
            let e = err(text);
            assert!(says.iter().all(|s| e.contains(s)), "{text:?}: {e}");
        }
    }

    #[test]
    fn the_example_studies_parse() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/studies");
        let mut names = Vec::new();
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "toml") {
                let s = Study::load(&path).unwrap_or_else(|e| panic!("{e}"));
                names.push((path.file_stem().unwrap().to_string_lossy().into_owned(), s));
            }
        }
        names.sort_by(|a, b| a.0.cmp(&b.0));
        let find = |n: &str| &names.iter().find(|(m, _)| m == n).unwrap_or_else(|| panic!("docs/studies/{n}.toml")).1;
        use MethodName::*;
        assert_eq!(find("room-oracle").methods, [Random, Cooccurrence, GroundTruth, RoomOracleAll, RoomOracleEntered, RoomOracleDoors, Checkpoints]);
        assert_eq!(find("tta").settings.tta, 8);
        assert!(find("goals-not-in-view").settings.goals_not_in_view);
        assert!(!find("baselines-only").methods.contains(&Checkpoints));
    }
}
