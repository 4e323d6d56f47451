//! Dataset folders: the manifest, shard files and random-access reading of samples.

use std::fs::File;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{EpisodeMaps, decode_record};
use crate::sim::Pose;
use crate::{Error, Result};

/// The checksum list of a dataset folder: one `SHA256  PATH` line (the `sha256sum` format, so
/// `sha256sum -c checksums.sha256` checks it too) for every file under the folder except itself
/// and hidden files (the lock, temporaries). Written last by `generate` and `merge`.
pub const CHECKSUMS: &str = "checksums.sha256";

/// Manifest format name and version.
pub const MANIFEST_FORMAT: &str = "ovexp-maps";
pub const MANIFEST_VERSION: u32 = 1;

/// The vocabulary a dataset was made with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VocabInfo {
    pub name: String,
    /// [`crate::vocab::Vocabulary::hash`].
    pub hash: String,
    pub other: String,
    /// Category names in channel order (channel `2 + i`).
    pub categories: Vec<String>,
}

/// One scene of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneEntry {
    pub id: String,
    /// `train` or `val` (no scene is in both).
    pub split: String,
    /// Where the scene was read from.
    pub source: String,
    /// `ok` or `failed`.
    pub status: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Shard file name under `shards/` (ok scenes).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
    #[serde(default)]
    pub navigable_m2: f32,
}

/// One episode record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEntry {
    pub scene: String,
    pub episode: u32,
    pub seed: u64,
    pub start: Pose,
    /// Shard file name under `shards/`.
    pub shard: String,
    pub offset: u64,
    pub length: u64,
    /// CRC32 of the compressed record bytes.
    pub crc32: u32,
    /// Steps of the stored snapshots; the last is the final map, the others are inputs.
    pub steps: Vec<u32>,
    /// Input snapshots dropped for too little explored area.
    pub skipped_snapshots: u32,
    pub explored_cells_final: u64,
    /// Fraction of the scene's navigable floor explored by the end of the episode
    /// ([`crate::plan::floor_coverage`]; 0 in datasets written before it was recorded).
    #[serde(default)]
    pub floor_coverage: f32,
}

/// Totals of a dataset.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    pub scenes_ok: usize,
    pub scenes_failed: usize,
    pub episodes: usize,
    /// Input maps (samples).
    pub maps: usize,
    pub skipped_snapshots: usize,
    pub bytes: u64,
}

/// `manifest.json`: everything needed to read and reproduce a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub format_version: u32,
    /// `ovexp <version>`.
    pub generator: String,
    /// The full generation config (see `factory::GenerateConfig`), as JSON.
    pub config: serde_json::Value,
    pub vocab: VocabInfo,
    /// `K/N` when this folder holds one part of a split job (`--shard K/N`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    pub scenes: Vec<SceneEntry>,
    pub episodes: Vec<EpisodeEntry>,
    pub summary: DatasetSummary,
}

impl Manifest {
    /// Recomputes the summary from scenes and episodes.
    pub fn summarize(&mut self) {
        self.summary = DatasetSummary {
            scenes_ok: self.scenes.iter().filter(|s| s.status == "ok").count(),
            scenes_failed: self.scenes.iter().filter(|s| s.status != "ok").count(),
            episodes: self.episodes.len(),
            maps: self.episodes.iter().map(|e| e.steps.len().saturating_sub(1)).sum(),
            skipped_snapshots: self.episodes.iter().map(|e| e.skipped_snapshots as usize).sum(),
            bytes: self.episodes.iter().map(|e| e.length).sum(),
        };
    }
}

/// A sample: input snapshot `snapshot` of episode `episode` (indices into the manifest).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SampleRef {
    pub episode: usize,
    pub snapshot: usize,
}

/// An opened dataset folder.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub manifest: Manifest,
}

/// A file name with no directory part: what a manifest may name under `shards/` (so a crafted
/// manifest cannot make `merge` or a reader touch files outside the dataset folder).
pub fn is_plain_file_name(name: &str) -> bool {
    !name.is_empty() && name != "." && name != ".." && !name.contains(['/', '\\', '\0']) && Path::new(name).file_name().is_some_and(|f| f == name)
}

impl Dataset {
    /// Opens `root/manifest.json`.
    pub fn open(root: &Path) -> Result<Self> {
        let path = root.join("manifest.json");
        let text = crate::io::read_text(&path)?;
        let manifest: Manifest = serde_json::from_str(&text).map_err(|e| Error::format(&path, format!("not a valid manifest: {e}")))?;
        if manifest.format != MANIFEST_FORMAT || manifest.format_version != MANIFEST_VERSION {
            return Err(Error::format(&path, format!("format {} v{}; this build reads {MANIFEST_FORMAT} v{MANIFEST_VERSION}", manifest.format, manifest.format_version)));
        }
        for (i, e) in manifest.episodes.iter().enumerate() {
            if !is_plain_file_name(&e.shard) || e.steps.is_empty() {
                return Err(Error::format(
                    &path,
                    format!("episode record {i} ({} #{}) is malformed (shard {:?} must be a plain file name under shards/)", e.scene, e.episode, e.shard),
                ));
            }
        }
        for s in &manifest.scenes {
            if let Some(sh) = s.shard.as_deref().filter(|sh| !is_plain_file_name(sh)) {
                return Err(Error::format(&path, format!("scene {}: shard {sh:?} is not a plain file name under shards/", s.id)));
            }
        }
        Ok(Dataset { root: root.to_path_buf(), manifest })
    }

    /// Checks that the dataset was generated with `vocab` (its categories' hash, recorded in the
    /// manifest): training and evaluation label channels, goal splits and `exclude` with it.
    pub fn require_vocabulary(&self, vocab: &crate::vocab::Vocabulary) -> Result<()> {
        let info = &self.manifest.vocab;
        if info.hash != vocab.hash() {
            return Err(Error::format(
                self.root.join("manifest.json"),
                format!(
                    "the dataset was generated with vocabulary {} (hash {}), but this run uses {} (hash {}); pass --vocab with the vocabulary file the dataset was generated with",
                    info.name,
                    info.hash,
                    vocab.name(),
                    vocab.hash()
                ),
            ));
        }
        Ok(())
    }

    /// Where scene `s` of the manifest was read from (recorded relative to the dataset folder
    /// when it lies inside it), and the scene loaded from there.
    pub fn load_scene(&self, s: &SceneEntry, vocab: &crate::vocab::Vocabulary) -> Result<(crate::scene::SceneSource, crate::scene::Scene)> {
        let source = if Path::new(&s.source).is_relative() { self.root.join(&s.source) } else { PathBuf::from(&s.source) };
        let src = crate::scene::source::discover(&source)?.into_iter().next().ok_or_else(|| Error::format(&source, "no scene here"))?;
        let scene = crate::scene::load(&src, vocab, &crate::scene::LoadOptions::default())?;
        Ok((src, scene))
    }

    /// Split of a scene (`train`, `val`), if known.
    pub fn scene_split(&self, scene: &str) -> Option<&str> {
        self.manifest.scenes.iter().find(|s| s.id == scene).map(|s| s.split.as_str())
    }

    /// Every input sample, optionally of one split only.
    pub fn samples(&self, split: Option<&str>) -> Vec<SampleRef> {
        let mut out = Vec::new();
        for (i, e) in self.manifest.episodes.iter().enumerate() {
            if let Some(s) = split {
                if self.scene_split(&e.scene) != Some(s) {
                    continue;
                }
            }
            for k in 0..e.steps.len().saturating_sub(1) {
                out.push(SampleRef { episode: i, snapshot: k });
            }
        }
        out
    }

    /// Path of a shard file.
    pub fn shard_path(&self, shard: &str) -> PathBuf {
        self.root.join("shards").join(shard)
    }

    /// The compressed bytes of episode `i`, checked against the manifest's CRC32.
    pub fn read_record(&self, i: usize) -> Result<Vec<u8>> {
        use std::io::{Read, Seek, SeekFrom};
        let e = self.manifest.episodes.get(i).ok_or_else(|| Error::Config(format!("episode {i} does not exist")))?;
        let path = self.shard_path(&e.shard);
        let what = format!("record {} episode {} (scene {})", i, e.episode, e.scene);
        let mut f = File::open(&path).map_err(|err| Error::io(&path, err))?;
        let len = f.metadata().map_err(|err| Error::io(&path, err))?.len();
        if e.offset.checked_add(e.length).map(|end| end > len).unwrap_or(true) {
            return Err(Error::format(&path, format!("{what}: shard is truncated ({len} bytes, record ends at {})", e.offset + e.length)));
        }
        f.seek(SeekFrom::Start(e.offset)).map_err(|err| Error::io(&path, err))?;
        let mut buf = vec![0u8; e.length as usize];
        f.read_exact(&mut buf).map_err(|err| Error::io(&path, err))?;
        let crc = crc32fast::hash(&buf);
        if crc != e.crc32 {
            return Err(Error::format(&path, format!("{what}: checksum mismatch (stored {:08x}, found {crc:08x}); the shard is corrupt, regenerate the scene", e.crc32)));
        }
        Ok(buf)
    }

    /// Decodes episode `i` (all its snapshots).
    pub fn read_episode(&self, i: usize) -> Result<EpisodeMaps> {
        let bytes = self.read_record(i)?;
        let e = &self.manifest.episodes[i];
        let maps = decode_record(&bytes).map_err(|m| Error::format(self.shard_path(&e.shard), format!("record {i} episode {} (scene {}): {m}", e.episode, e.scene)))?;
        if maps.steps != e.steps {
            return Err(Error::format(self.shard_path(&e.shard), format!("record {i}: snapshot steps differ from the manifest")));
        }
        if maps.categories != self.manifest.vocab.categories.len() {
            return Err(Error::format(self.shard_path(&e.shard), format!("record {i}: {} categories, manifest has {}", maps.categories, self.manifest.vocab.categories.len())));
        }
        Ok(maps)
    }

    /// Dense `(N + 2) × M × M` u8 input map of a sample.
    pub fn sample_dense(&self, s: SampleRef) -> Result<Vec<u8>> {
        let maps = self.read_episode(s.episode)?;
        maps.snapshots.get(s.snapshot).map(|m| m.to_dense()).ok_or_else(|| Error::Config(format!("episode {} has no snapshot {}", s.episode, s.snapshot)))
    }

    /// Checks every record's checksum and decodes it; returns the number of records checked.
    /// Whether the folder has a [`CHECKSUMS`] file (datasets written before it existed have not).
    pub fn has_checksums(&self) -> bool {
        self.root.join(CHECKSUMS).exists()
    }

    /// Checks the vocabulary hash, `config.json` against the manifest, every file against
    /// [`CHECKSUMS`] (when present) and every record's CRC32 and decoding; returns the records.
    pub fn verify(&self) -> Result<usize> {
        let path = self.root.join("manifest.json");
        let v = &self.manifest.vocab;
        if crate::vocab::category_hash(v.categories.iter().map(String::as_str), &v.other) != v.hash {
            return Err(Error::format(
                &path,
                "the vocabulary's category names do not match the hash recorded beside them (a name was changed or corrupted); regenerate the dataset",
            ));
        }
        // config.json (absent in merged folders) must describe the same generation as the manifest
        let cfg_path = self.root.join("config.json");
        if cfg_path.exists() {
            let c: serde_json::Value = serde_json::from_str(&crate::io::read_text(&cfg_path)?).map_err(|e| Error::format(&cfg_path, format!("not JSON: {e}")))?;
            if c.get("config") != Some(&self.manifest.config) || c.get("vocab").and_then(|h| h.as_str()) != Some(v.hash.as_str()) {
                return Err(Error::format(&cfg_path, "does not match manifest.json (generator config or vocabulary hash differ): the file is corrupt or from another dataset"));
            }
        }
        // records first: a damaged record is named by its index, episode and scene
        for i in 0..self.manifest.episodes.len() {
            self.read_episode(i)?;
        }
        if self.has_checksums() {
            verify_checksums(&self.root)?;
        }
        Ok(self.manifest.episodes.len())
    }
}

/// The files of `root` that [`CHECKSUMS`] lists, relative, `/`-separated and sorted.
fn listed_files(root: &Path) -> Result<Vec<String>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<String>) -> Result<()> {
        for e in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
            let e = e.map_err(|e| Error::io(dir, e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let path = e.path();
            if name.starts_with('.') || (dir == root && name == CHECKSUMS) {
                continue;
            }
            if e.file_type().map_err(|err| Error::io(&path, err))?.is_dir() {
                walk(root, &path, out)?;
            } else {
                let rel = path.strip_prefix(root).expect("walked under root");
                out.push(rel.components().map(|c| c.as_os_str().to_string_lossy()).collect::<Vec<_>>().join("/"));
            }
        }
        Ok(())
    }
    let mut out = Vec::new();
    walk(root, root, &mut out)?;
    out.sort();
    Ok(out)
}

fn sha256_file(path: &Path) -> Result<String> {
    use sha2::{Digest, Sha256};
    use std::io::Read;
    let mut f = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf).map_err(|e| Error::io(path, e))?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(crate::io::hex(&h.finalize()))
}

/// Writes [`CHECKSUMS`] for every file now under `root` (atomically).
pub fn write_checksums(root: &Path) -> Result<()> {
    let mut text = String::new();
    for rel in listed_files(root)? {
        text += &format!("{}  {rel}\n", sha256_file(&root.join(&rel))?);
    }
    crate::io::write_atomic(&root.join(CHECKSUMS), text.as_bytes())
}

/// Recomputes every checksum of [`CHECKSUMS`]: a changed, missing or unlisted file is an error
/// naming it; so is a malformed line.
fn verify_checksums(root: &Path) -> Result<()> {
    let list = root.join(CHECKSUMS);
    let text = crate::io::read_text(&list)?;
    let mut listed = std::collections::BTreeSet::new();
    for (i, line) in text.lines().enumerate() {
        let bad = |msg: &str| Error::Parse { path: list.clone(), line: i + 1, msg: msg.into() };
        let (hash, rel) = line.split_once("  ").ok_or_else(|| bad("not `SHA256  PATH`: the checksum list is corrupt; regenerate or re-copy the dataset"))?;
        if hash.len() != 64 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(bad("not a SHA-256 in hex: the checksum list is corrupt; regenerate or re-copy the dataset"));
        }
        if rel.is_empty() || rel.split('/').any(|c| !is_plain_file_name(c)) {
            return Err(bad("the path is not a plain relative path inside the dataset"));
        }
        let path = root.join(rel);
        if !path.is_file() {
            return Err(Error::format(&path, format!("listed in {CHECKSUMS} but missing: the dataset is incomplete; re-copy it")));
        }
        let actual = sha256_file(&path)?;
        if actual != hash {
            return Err(Error::format(&path, format!("its SHA-256 is {actual}, {CHECKSUMS} records {hash}: the file was changed or corrupted; regenerate or re-copy the dataset")));
        }
        listed.insert(rel.to_string());
    }
    if let Some(extra) = listed_files(root)?.into_iter().find(|f| !listed.contains(f)) {
        return Err(Error::format(root.join(&extra), format!("not listed in {CHECKSUMS}: a file was added to the dataset after it was written; remove it or regenerate")));
    }
    Ok(())
}
