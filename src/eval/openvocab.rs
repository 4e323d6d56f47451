//! Open-vocabulary test-time maps (paper Sec. "Vision-based Mapping", Eq. 2; Table "map type"):
//! what the evaluation's agent maps when a checkpoint is scored on [`TestMaps::OpenVocabulary`].
//!
//! OVExp trains on language maps (Eq. 1) of a fixed category list and is meant to be *tested*
//! on maps built from dense pixel features (LSeg, MaskCLIP), so that anything the camera sees —
//! also objects never named in training — reaches the map with a feature aligned to its name.
//! Here a **dense-feature sensor** stands in for LSeg: every pixel that sees an object instance
//! carries the text embedding of the instance's own HM3DSem raw name (a training category's raw
//! name, an unseen-split object's, or a name outside the vocabulary alike), embedded with the
//! checkpoint's text encoder. The points are binned as the categorical mapper bins its labels
//! ([`crate::embed::langmap::feature_cell`]) and each cell keeps Eq. 2's running mean with its
//! count ([`FeatureCounts`]), not the categorical map's maximum. Room structure (walls, floors,
//! ceilings, door frames: the vocabulary's structural raw names) carries no feature: its cells
//! are explored background (`other`), as Eq. 1 has them; the obstacle and explored planes are
//! the categorical mapper's.
//!
//! **The raw-name table** ([`raw_name_table`]): the checkpoint's own table, then the shipped
//! table of every raw name the procedural generator can emit ([`PROCEDURAL_RAW_NAMES`]; the
//! quick start needs no weights), then the cache of earlier runs (`raw-names.safetensors` in
//! the output folder); names still missing are embedded once with the encoder's weights
//! (`--encoder-weights`, the same SHA-256 as the checkpoint's table) and cached.
//!
//! **The modality gap** ([`FeatureNoise`], [`TestMaps::OpenVocabularyNoisy`]): a simulation of
//! dense CLIP features, not dense CLIP. Each instance's pixels carry a feature on the unit sphere
//! at cosine `cosine` to the clean text embedding of its name (the rest of the vector a random
//! direction orthogonal to it); the direction is one of `variants` drawn per name, chosen per
//! instance, so an object's pixels agree with each other — dense CLIP features are smooth over an
//! object, and independent per-pixel noise would average away in Eq. 2's mean, which real
//! features do not. In every frame, each instance in view is dropped with probability `dropout`
//! (its pixels carry no feature that frame: a small or far object blurred into the background).
//! The draws are pure functions of the evaluation's seed, the scene, the instance and, for the
//! dropout, the episode and frame — the same for every checkpoint.

use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::embed::EmbeddingTable;
use crate::embed::langmap::FeatureCounts;
use crate::vocab::{Label, Vocabulary};
use crate::{Error, Result};

pub use crate::embed::features::{PROCEDURAL_RAW_NAMES, gaussian, noisy_feature};

/// The cache file of raw-name embeddings in an evaluation's output folder.
pub const RAW_NAME_CACHE: &str = "raw-names.safetensors";

/// Which maps a checkpoint reads at test time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TestMaps {
    /// Eq. 1 on the agent's categorical map of the training categories (the default; what the
    /// checkpoints trained on). Unseen-split objects are `other`.
    Language,
    /// Eq. 2 of the dense-feature sensor: every instance by its raw name, clean features.
    OpenVocabulary,
    /// Eq. 2 with the modality-gap model ([`FeatureNoise`], `settings.feature_noise`).
    OpenVocabularyNoisy,
}

impl TestMaps {
    pub const EVERY: [TestMaps; 3] = [TestMaps::Language, TestMaps::OpenVocabulary, TestMaps::OpenVocabularyNoisy];

    /// The name `--test-maps` and study files give it.
    pub fn name(self) -> &'static str {
        match self {
            TestMaps::Language => "language",
            TestMaps::OpenVocabulary => "open-vocabulary",
            TestMaps::OpenVocabularyNoisy => "open-vocabulary-noisy",
        }
    }

    /// Parses a name ([`Self::name`]).
    ///
    /// # Errors
    /// A message listing the names.
    pub fn parse(s: &str) -> std::result::Result<TestMaps, String> {
        TestMaps::EVERY.into_iter().find(|t| t.name() == s.trim()).ok_or_else(|| {
            format!("unknown test maps {s:?}: give any of {}", TestMaps::EVERY.map(TestMaps::name).join(", "))
        })
    }

    /// Whether the agent needs the dense-feature sensor for them.
    pub fn is_open_vocabulary(self) -> bool {
        self != TestMaps::Language
    }
}

/// The modality-gap model of [`TestMaps::OpenVocabularyNoisy`] (`[settings.feature_noise]`; see
/// the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeatureNoise {
    /// Cosine between a pixel's feature and the clean text embedding of its name. Default 0.3:
    /// CLIP ViT-B/32's image–text cosine of matching pairs is of this order (CLIPScore, Hessel
    /// et al. 2021, rescales it by w = 2.5 because it rarely exceeds 0.4); LSeg's pixel–label
    /// cosines are not published — treat 0.3 as a pessimistic stated assumption.
    pub cosine: f32,
    /// Probability that an instance in view carries no feature in a frame. Default 0.2, an
    /// assumption (not measured).
    pub dropout: f32,
    /// Noisy directions drawn per name (an instance takes one of them).
    pub variants: usize,
}

impl Default for FeatureNoise {
    fn default() -> Self {
        FeatureNoise { cosine: 0.3, dropout: 0.2, variants: 8 }
    }
}

impl FeatureNoise {
    /// Checks the values, naming the key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        if !(self.cosine.is_finite() && self.cosine > 0.0 && self.cosine <= 1.0) {
            return Err(format!("settings.feature_noise.cosine = {}: give the feature–text cosine in (0, 1] (1 is no noise; CLIP's image–text cosine: about 0.3)", self.cosine));
        }
        if !(self.dropout.is_finite() && (0.0..1.0).contains(&self.dropout)) {
            return Err(format!("settings.feature_noise.dropout = {}: give a probability in [0, 1)", self.dropout));
        }
        if !(1..=64).contains(&self.variants) {
            return Err(format!("settings.feature_noise.variants = {}: give 1 to 64 noisy directions per name", self.variants));
        }
        Ok(())
    }
}

/// The raw names of `scene`'s instances that carry a feature on open-vocabulary maps: every
/// instance but the unknown (id 0) and room structure.
pub fn featured_raw_names<'a>(entries: impl IntoIterator<Item = (u16, &'a str)>, vocab: &Vocabulary) -> BTreeSet<String> {
    entries.into_iter().filter(|(id, raw)| *id != 0 && vocab.classify(raw) != Label::Structural).map(|(_, raw)| raw.to_string()).collect()
}

/// The raw names of the scenes whose descriptors (`*.semantic.txt`) are `descriptors`.
///
/// # Errors
/// A descriptor that cannot be read or parsed, naming it.
pub fn raw_names_of(descriptors: &[PathBuf], vocab: &Vocabulary) -> Result<BTreeSet<String>> {
    let mut out = BTreeSet::new();
    for path in descriptors {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let table = crate::scene::SemanticTable::parse(&text, path)?;
        out.extend(featured_raw_names(table.entries.iter().map(|e| (e.id, e.raw_name.as_str())), vocab));
    }
    Ok(out)
}

/// An embedding for every name of `names`, with the encoder of `base` (the checkpoint's table):
/// looked up in `base`, the shipped [`PROCEDURAL_RAW_NAMES`] and the cache `cache` (when they
/// were made with the same encoder weights), the rest embedded with `weights` and added to the
/// cache. Returns the table and how many names were embedded now.
///
/// # Errors
/// Names missing without `weights` (naming some and the encoder to pass), weights that are not
/// the table's, an unreadable cache.
pub fn raw_name_table(base: &EmbeddingTable, names: &BTreeSet<String>, weights: Option<&Path>, cache: &Path) -> Result<(EmbeddingTable, usize)> {
    let same = |t: &EmbeddingTable| t.encoder == base.encoder && t.weights_sha256 == base.weights_sha256 && t.dim == base.dim && t.prompt == base.prompt;
    let shipped = EmbeddingTable::from_bytes(PROCEDURAL_RAW_NAMES).map_err(|e| Error::Runtime(format!("the shipped raw-name table is broken: {e}")))?;
    let cached = match cache.exists() {
        true => Some(EmbeddingTable::load(cache)?),
        false => None,
    };
    let sources: Vec<&EmbeddingTable> = std::iter::once(base).chain([&shipped].into_iter().filter(|t| same(t))).chain(cached.iter().filter(|t| same(t))).collect();
    let mut found: Vec<(String, Vec<f32>)> = Vec::new();
    let mut missing: Vec<String> = Vec::new();
    for n in names {
        match sources.iter().find_map(|t| t.get(n).ok()) {
            Some(v) => found.push((n.clone(), v.to_vec())),
            None => missing.push(n.clone()),
        }
    }
    // a table's rows as (name, feature), and a table of such rows with `base`'s encoder
    let rows = |t: &EmbeddingTable| t.names.iter().map(|n| (n.clone(), t.get(n).expect("its own name").to_vec())).collect::<Vec<_>>();
    let table_of = |rows: Vec<(String, Vec<f32>)>, normalized: bool, command: &str| {
        let (n, v): (Vec<String>, Vec<Vec<f32>>) = rows.into_iter().unzip();
        EmbeddingTable::new(n, v.concat(), base.dim, &base.encoder, &base.weights_sha256, &base.prompt, normalized, command).map_err(Error::Config)
    };
    if !missing.is_empty() {
        let Some(weights) = weights else {
            let shown = missing.iter().take(5).map(|n| format!("{n:?}")).collect::<Vec<_>>().join(", ");
            return Err(Error::Config(format!(
                "open-vocabulary test maps: {} raw names of the evaluated scenes ({shown}{}) have no embedding of encoder {} (in the checkpoint's table, the shipped raw-name table or {}): pass --encoder-weights DIR with that encoder's weights (SHA-256 {}) to embed them once",
                missing.len(),
                if missing.len() > 5 { ", …" } else { "" },
                base.encoder,
                cache.display(),
                base.weights_sha256
            )));
        };
        let fresh = crate::embed::embed_like(base, &missing, weights, "ovexp-eval --test-maps open-vocabulary (raw names of the evaluated scenes)")?;
        // the cache keeps what it had and the new names
        let mut keep: Vec<(String, Vec<f32>)> = cached.iter().filter(|t| same(t)).flat_map(rows).collect();
        keep.extend(rows(&fresh));
        table_of(keep, fresh.normalized, &fresh.command)?.save(cache)?;
        found.extend(rows(&fresh));
    }
    found.sort_by(|a, b| a.0.cmp(&b.0));
    Ok((table_of(found, base.normalized, "raw names of the evaluated scenes")?, missing.len()))
}

/// The feature vocabulary of open-vocabulary maps: every raw name's feature (or, with noise,
/// `variants` noisy features per name), then the background (`other`) as the last row —
/// the class table a checkpoint folds once ([`super::policy::Predictor::fold_classes`]).
#[derive(Debug, Clone)]
pub struct FeatureVocabulary {
    pub names: Vec<String>,
    index: HashMap<String, u32>,
    /// Rows per name (1 clean, `variants` noisy).
    pub variants: usize,
    /// `[names × variants + 1, C]`: row `name · variants + v`, then the background.
    pub table: Vec<f32>,
    pub dim: usize,
    /// Per-frame dropout of an instance (0 clean).
    pub dropout: f32,
    seed: u64,
}

impl FeatureVocabulary {
    /// The vocabulary of `raw` (a [`raw_name_table`]) with background embedding `other`; with
    /// `noise`, each name gets `noise.variants` unit features at cosine `noise.cosine` to its
    /// clean embedding, drawn from `seed`.
    pub fn new(raw: &EmbeddingTable, other: &[f32], noise: Option<FeatureNoise>, seed: u64) -> Self {
        let dim = raw.dim;
        let variants = noise.map_or(1, |n| n.variants);
        let mut table = Vec::with_capacity((raw.names.len() * variants + 1) * dim);
        for name in &raw.names {
            let f = raw.get(name).expect("the table's own name");
            match noise {
                None => table.extend_from_slice(f),
                Some(n) => {
                    for v in 0..variants {
                        let mut rng = ChaCha8Rng::seed_from_u64(crate::io::hash_seed(&[b"ovexp feature noise", &seed.to_le_bytes(), name.as_bytes(), &(v as u64).to_le_bytes()]));
                        table.extend(noisy_feature(f, n.cosine, &mut rng));
                    }
                }
            }
        }
        table.extend_from_slice(other);
        let index = raw.names.iter().enumerate().map(|(i, n)| (n.clone(), i as u32)).collect();
        FeatureVocabulary { names: raw.names.clone(), index, variants, table, dim, dropout: noise.map_or(0.0, |n| n.dropout), seed }
    }

    /// Rows of the table (names × variants, then the background).
    pub fn rows(&self) -> usize {
        self.names.len() * self.variants + 1
    }

    /// The background row (`other`).
    pub fn background(&self) -> usize {
        self.names.len() * self.variants
    }

    /// The row the pixels of instance `id` (raw name `raw`) of scene `scene` carry; `None` for
    /// a name without a feature (room structure, the unknown instance).
    pub fn row_of(&self, scene: &str, id: u16, raw: &str) -> Option<u32> {
        let i = *self.index.get(raw)?;
        let v = if self.variants > 1 {
            (crate::io::hash_seed(&[b"ovexp feature variant", &self.seed.to_le_bytes(), scene.as_bytes(), &id.to_le_bytes()]) % self.variants as u64) as u32
        } else {
            0
        };
        Some(i * self.variants as u32 + v)
    }

    /// Whether instance `id` is dropped in `frame` of the episode with key `key`.
    pub fn dropped(&self, key: u64, frame: u64, id: u16) -> bool {
        self.dropout > 0.0 && super::detector::draws(key ^ 0x6f70_656e_766f_6361, frame, id).0 < self.dropout as f64
    }
}

/// The dense-feature sensor of one episode: the feature row of every instance of the world's
/// scene (by id), the vocabulary's dropout, and the map it fills.
#[derive(Debug, Clone)]
pub struct FeatureSensor<'v> {
    pub vocabulary: &'v FeatureVocabulary,
    /// Per instance id: its feature row, `u32::MAX` for none.
    rows: Vec<u32>,
    key: u64,
    /// This frame's dropout draw of each instance hit (0 unknown, 1 kept, 2 dropped).
    dropped: Vec<u8>,
    drawn: Vec<u16>,
    pub counts: FeatureCounts,
}

impl<'v> FeatureSensor<'v> {
    /// The sensor for an episode (detector key `key`) in scene `scene` on a `size × size` map.
    pub fn new(vocabulary: &'v FeatureVocabulary, scene: &crate::scene::Scene, key: u64, size: usize) -> Self {
        let mut rows = vec![u32::MAX; scene.objects.iter().map(|o| o.id as usize + 1).max().unwrap_or(0)];
        for o in &scene.objects {
            if o.id != 0 && o.label != Label::Structural {
                rows[o.id as usize] = vocabulary.row_of(&scene.id, o.id, &o.raw_name).unwrap_or(u32::MAX);
            }
        }
        let n = rows.len();
        FeatureSensor { vocabulary, rows, key, dropped: vec![0; n], drawn: Vec::new(), counts: FeatureCounts::new(size) }
    }

    /// Adds one frame's hits (`frame`: steps taken so far): every hit that the categorical
    /// mapper would label adds its instance's feature row to its cell.
    pub fn observe(&mut self, hits: &[crate::sim::sensor::Hit], frame_no: u64, map: &crate::mapping::MapConfig, frame: &crate::mapping::MapFrame, level: crate::mapping::Level) {
        for h in hits {
            let Some(&row) = self.rows.get(h.id as usize) else { continue };
            if row == u32::MAX {
                continue;
            }
            let Some(cell) = crate::embed::langmap::feature_cell(frame, map, level, h.x, h.y, h.z) else { continue };
            let d = &mut self.dropped[h.id as usize];
            if *d == 0 {
                *d = 1 + self.vocabulary.dropped(self.key, frame_no, h.id) as u8;
                self.drawn.push(h.id);
            }
            if *d == 2 {
                continue;
            }
            self.counts.add(cell, row, 1);
        }
        for id in self.drawn.drain(..) {
            self.dropped[id as usize] = 0;
        }
    }
}

/// A checkpoint's open-vocabulary test maps: which ([`TestMaps`]), their feature vocabulary and
/// its rows folded into the checkpoint's patch weights (once per evaluation).
pub struct OpenVocabModel {
    pub maps: TestMaps,
    pub vocabulary: FeatureVocabulary,
    pub folded: super::policy::FoldedClasses,
}

impl OpenVocabModel {
    /// `maps` (an open-vocabulary kind) for `predictor` over the raw names `raw`, with `noise`
    /// for [`TestMaps::OpenVocabularyNoisy`] and the evaluation's `seed`.
    ///
    /// # Errors
    /// `raw` not of the checkpoint's embedding size, or too many rows to index.
    pub fn new(predictor: &super::policy::Predictor, maps: TestMaps, raw: &EmbeddingTable, noise: FeatureNoise, seed: u64) -> Result<Self> {
        assert!(maps.is_open_vocabulary(), "language maps need no feature vocabulary");
        let other = predictor.goal_embedding(&predictor.other)?;
        let noise = (maps == TestMaps::OpenVocabularyNoisy).then_some(noise);
        let vocabulary = FeatureVocabulary::new(raw, &other, noise, seed);
        let folded = predictor.fold_classes(vocabulary.table.clone())?;
        Ok(OpenVocabModel { maps, vocabulary, folded })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(v: &[f32]) -> Vec<f32> {
        let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
        v.iter().map(|x| x / n).collect()
    }

    fn cos(a: &[f32], b: &[f32]) -> f32 {
        let d: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        d / (a.iter().map(|x| x * x).sum::<f32>().sqrt() * b.iter().map(|x| x * x).sum::<f32>().sqrt())
    }

    fn table(names: &[&str], dim: usize) -> EmbeddingTable {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let v: Vec<f32> = names.iter().flat_map(|_| unit(&(0..dim).map(|_| gaussian(&mut rng)).collect::<Vec<_>>())).collect();
        EmbeddingTable::new(names.iter().map(|s| s.to_string()).collect(), v, dim, "enc", "sha", "{}", true, "test").unwrap()
    }

    #[test]
    fn noisy_features_lie_on_the_sphere_at_the_stated_cosine_in_random_directions() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let f = unit(&(0..64).map(|_| gaussian(&mut rng)).collect::<Vec<_>>());
        let mut a = ChaCha8Rng::seed_from_u64(9);
        let (x, y) = (noisy_feature(&f, 0.3, &mut a), noisy_feature(&f, 0.3, &mut a));
        for v in [&x, &y] {
            assert!((v.iter().map(|x| x * x).sum::<f32>().sqrt() - 1.0).abs() < 1e-5);
            assert!((cos(v, &f) - 0.3).abs() < 1e-5, "{}", cos(v, &f));
        }
        // two draws share only the clean part: cos ≈ 0.09 plus a small random term
        assert!((cos(&x, &y) - 0.09).abs() < 0.4, "{}", cos(&x, &y));
        assert_ne!(x, y);
        assert_eq!(noisy_feature(&f, 1.0, &mut a), f);
        // a feature of norm 2 keeps its norm
        let g: Vec<f32> = f.iter().map(|v| 2.0 * v).collect();
        assert!((noisy_feature(&g, 0.5, &mut a).iter().map(|x| x * x).sum::<f32>().sqrt() - 2.0).abs() < 1e-4);
    }

    #[test]
    fn feature_rows_are_fixed_per_instance_and_dropout_per_frame_at_its_rate() {
        let t = table(&["chair", "couch", "microwave"], 16);
        let other = vec![0.25f32; 16];
        let clean = FeatureVocabulary::new(&t, &other, None, 0);
        assert_eq!((clean.rows(), clean.background(), clean.variants), (4, 3, 1));
        assert_eq!(clean.row_of("s", 5, "couch"), Some(1));
        assert_eq!(clean.row_of("s", 5, "wall"), None);
        assert_eq!(&clean.table[16..32], t.get("couch").unwrap());
        assert_eq!(&clean.table[48..], &other[..]);
        assert!(!(0..1000).any(|f| clean.dropped(1, f, 5)), "clean features are never dropped");
        let noise = FeatureNoise { cosine: 0.4, dropout: 0.25, variants: 4 };
        let noisy = FeatureVocabulary::new(&t, &other, Some(noise), 0);
        assert_eq!(noisy.rows(), 13);
        let r = noisy.row_of("s", 5, "couch").unwrap();
        assert_eq!(r / 4, 1, "a couch instance takes one of the couch's rows");
        assert_eq!(noisy.row_of("s", 5, "couch"), Some(r), "the same row every time");
        let variants: BTreeSet<u32> = (0..40u16).map(|id| noisy.row_of("s", id, "couch").unwrap()).collect();
        assert_eq!(variants.len(), 4, "instances spread over the variants");
        for v in 0..4 {
            let row = &noisy.table[(4 + v) * 16..(5 + v) * 16];
            assert!((cos(row, t.get("couch").unwrap()) - 0.4).abs() < 1e-5);
        }
        assert_eq!(FeatureVocabulary::new(&t, &other, Some(noise), 0).table, noisy.table, "a pure function of the seed");
        assert_ne!(FeatureVocabulary::new(&t, &other, Some(noise), 1).table, noisy.table);
        let dropped = (0..4000u64).filter(|&f| noisy.dropped(7, f, 5)).count() as f64 / 4000.0;
        assert!((dropped - 0.25).abs() < 0.03, "{dropped}");
    }

    #[test]
    fn raw_names_come_from_the_tables_and_the_cache_and_missing_ones_say_how_to_embed_them() {
        let dir = tempfile::tempdir().unwrap();
        let base = table(&["chair", "other"], 8);
        let cache = dir.path().join(RAW_NAME_CACHE);
        let names: BTreeSet<String> = ["chair", "armchair", "lava lamp"].iter().map(|s| s.to_string()).collect();
        let err = raw_name_table(&base, &names, None, &cache).unwrap_err().to_string();
        for says in ["2 raw names", "\"armchair\"", "\"lava lamp\"", "--encoder-weights", "enc", "sha"] {
            assert!(err.contains(says), "{says}: {err}");
        }
        // names in the cache (same encoder) are found there
        let cached = table(&["armchair", "lava lamp"], 8);
        cached.save(&cache).unwrap();
        let (t, now) = raw_name_table(&base, &names, None, &cache).unwrap();
        assert_eq!((t.names.clone(), now), (vec!["armchair".to_string(), "chair".into(), "lava lamp".into()], 0));
        assert_eq!(t.get("chair").unwrap(), base.get("chair").unwrap());
        assert_eq!(t.get("lava lamp").unwrap(), cached.get("lava lamp").unwrap());
        // a cache of another encoder is not used
        let mut foreign = cached.clone();
        foreign.weights_sha256 = "other weights".into();
        foreign.save(&cache).unwrap();
        assert!(raw_name_table(&base, &names, None, &cache).is_err());
    }

    #[test]
    fn test_map_names_parse_and_say_what_to_give() {
        for t in TestMaps::EVERY {
            assert_eq!(TestMaps::parse(t.name()), Ok(t));
        }
        assert!(TestMaps::parse("vision").unwrap_err().contains("language, open-vocabulary, open-vocabulary-noisy"));
        assert!(FeatureNoise::default().validate().is_ok());
        assert!(FeatureNoise { variants: 0, ..Default::default() }.validate().unwrap_err().contains("variants"));
    }

    #[test]
    fn the_shipped_raw_name_table_holds_every_raw_name_the_generator_uses_with_the_training_tables_encoder() {
        let shipped = EmbeddingTable::from_bytes(PROCEDURAL_RAW_NAMES).unwrap();
        let vocab = Vocabulary::embedded();
        assert_eq!(shipped.names, crate::embed::vocabulary_raw_names(vocab));
        let base = EmbeddingTable::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors")).unwrap();
        assert_eq!((shipped.encoder.as_str(), shipped.weights_sha256.as_str(), shipped.prompt.as_str()), (base.encoder.as_str(), base.weights_sha256.as_str(), base.prompt.as_str()));
        // the names both tables hold were embedded alike
        let both: Vec<&String> = base.names.iter().filter(|n| shipped.contains(n)).collect();
        assert!(both.len() > 100);
        for n in both {
            let (a, b) = (base.get(n).unwrap(), shipped.get(n).unwrap());
            assert!(a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5), "{n}");
        }
    }
}
