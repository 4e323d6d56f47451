//! Dataset folders: the manifest, shard files and random-access reading of samples. A manifest
//! is checked for consistency ([`Manifest::check`]) when it is opened, verified, and before
//! `generate` or `merge` writes one.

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
    /// Navigable area of all storeys together (m²).
    #[serde(default)]
    pub navigable_m2: f32,
    /// The scene's storeys, lowest first ([`crate::scene::Storey`]); empty in datasets written
    /// before storeys were recorded (they mapped the lowest floor only).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub storeys: Vec<StoreyEntry>,
}

/// One storey of a scene, as the factory used it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoreyEntry {
    /// 0 = the lowest storey.
    pub index: u32,
    /// Height of the storey's floor (world y, m).
    pub floor_height: f32,
    /// The storey's height band (world y, m): map hits outside `[band_bottom, band_top]` are
    /// another storey's and are dropped. `band_top` is `None` for the top storey (open above).
    pub band_bottom: f32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub band_top: Option<f32>,
    /// Navigable area of the storey for the factory's agent (m²).
    pub navigable_m2: f32,
    /// Episodes started on this storey.
    pub episodes: u32,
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
    /// Index of the storey the episode ran on (0 = lowest; [`SceneEntry::storeys`]).
    #[serde(default)]
    pub storey: u32,
    /// Floor height of that storey (world y, m).
    #[serde(default)]
    pub floor_height: f32,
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
    /// The full generation config ([`super::GenerateConfig`]), as JSON.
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
    /// The summary that the scenes and episodes add up to.
    pub fn recount(&self) -> DatasetSummary {
        DatasetSummary {
            scenes_ok: self.scenes.iter().filter(|s| s.status == "ok").count(),
            scenes_failed: self.scenes.iter().filter(|s| s.status != "ok").count(),
            episodes: self.episodes.len(),
            maps: self.episodes.iter().map(|e| e.steps.len().saturating_sub(1)).sum(),
            skipped_snapshots: self.episodes.iter().map(|e| e.skipped_snapshots as usize).sum(),
            bytes: self.episodes.iter().fold(0u64, |a, e| a.saturating_add(e.length)),
        }
    }

    /// Recomputes the summary from scenes and episodes.
    pub fn summarize(&mut self) {
        self.summary = self.recount();
    }

    /// Checks that the manifest is consistent; an [`Error::Format`] for `path` (where the
    /// manifest is or is to be written) naming the first inconsistent entry otherwise. See
    /// [`Manifest::inconsistency`] for the rules.
    pub fn check(&self, path: &Path) -> Result<()> {
        match self.inconsistency() {
            Some(msg) => Err(Error::format(path, msg)),
            None => Ok(()),
        }
    }

    /// The first inconsistency of the manifest, naming the entry and how to fix it, or `None`:
    /// - scene ids are unique, and no shard file is named by two scenes;
    /// - every episode names a scene of `scenes` whose status is `ok`, and lies in that scene's
    ///   shard; no two episodes have the same scene and episode number;
    /// - the byte ranges (`offset`, `length`) of the records of one shard do not overlap;
    /// - `summary` is what [`Manifest::summarize`] computes.
    ///
    /// Every manifest that `generate` and `merge` write satisfies these (both check before
    /// writing). That records lie inside their shard files is checked when they are read.
    pub fn inconsistency(&self) -> Option<String> {
        use std::collections::HashMap;
        const FIX: &str = "the manifest was edited or is corrupt; restore it or regenerate the dataset";
        let mut scenes: HashMap<&str, (usize, &SceneEntry)> = HashMap::with_capacity(self.scenes.len());
        let mut shards: HashMap<&str, &str> = HashMap::new();
        for (i, s) in self.scenes.iter().enumerate() {
            if let Some((j, _)) = scenes.insert(s.id.as_str(), (i, s)) {
                return Some(format!("scene {} is listed twice in scenes (entries {j} and {i}); a scene is generated once per dataset: {FIX}", s.id));
            }
            if let Some(sh) = s.shard.as_deref() {
                if let Some(other) = shards.insert(sh, s.id.as_str()) {
                    return Some(format!("scenes {other} and {} both name shard {sh:?}; each scene has its own shard file: {FIX}", s.id));
                }
            }
        }
        let mut episodes: HashMap<(&str, u32), usize> = HashMap::with_capacity(self.episodes.len());
        let mut ranges: HashMap<&str, Vec<(u64, u64, usize)>> = HashMap::new();
        for (i, e) in self.episodes.iter().enumerate() {
            let what = || format!("episode record {i} ({} #{})", e.scene, e.episode);
            let Some(&(_, s)) = scenes.get(e.scene.as_str()) else {
                return Some(format!("{} names scene {:?}, which is not in scenes; {FIX}", what(), e.scene));
            };
            if s.status != "ok" {
                return Some(format!("{} belongs to scene {}, whose status is {:?}, not \"ok\" (a failed scene has no episodes); {FIX}", what(), s.id, s.status));
            }
            if s.shard.as_deref() != Some(e.shard.as_str()) {
                let scene_shard = s.shard.as_deref().map_or("none".to_string(), |sh| format!("{sh:?}"));
                return Some(format!("{} is stored in shard {:?}, but its scene {} names shard {scene_shard}; {FIX}", what(), e.shard, s.id));
            }
            if let Some(j) = episodes.insert((e.scene.as_str(), e.episode), i) {
                return Some(format!("episode records {j} and {i} are both episode #{} of scene {}; {FIX}", e.episode, e.scene));
            }
            let Some(end) = e.offset.checked_add(e.length) else {
                return Some(format!("{}: offset {} + length {} is past any file; {FIX}", what(), e.offset, e.length));
            };
            ranges.entry(e.shard.as_str()).or_default().push((e.offset, end, i));
        }
        let mut shard_names: Vec<&str> = ranges.keys().copied().collect();
        shard_names.sort_unstable();
        for sh in shard_names {
            let r = ranges.get_mut(sh).expect("a listed shard");
            r.sort_unstable();
            // the record reaching furthest so far: the next one must start at or after its end
            let mut last = r[0];
            for &cur in &r[1..] {
                if cur.0 < last.1 && cur.1 > cur.0 {
                    let (a, b) = (&self.episodes[last.2], &self.episodes[cur.2]);
                    return Some(format!(
                        "episode records {} ({} #{}, bytes {}..{}) and {} ({} #{}, bytes {}..{}) overlap in shard {sh:?}; {FIX}",
                        last.2, a.scene, a.episode, last.0, last.1, cur.2, b.scene, b.episode, cur.0, cur.1
                    ));
                }
                if cur.1 > last.1 {
                    last = cur;
                }
            }
        }
        let (s, want) = (&self.summary, self.recount());
        let mut wrong = Vec::new();
        let mut field = |name: &str, found: u64, expected: u64| {
            if found != expected {
                wrong.push(format!("summary.{name} is {found}, the entries add up to {expected}"));
            }
        };
        field("scenes_ok", s.scenes_ok as u64, want.scenes_ok as u64);
        field("scenes_failed", s.scenes_failed as u64, want.scenes_failed as u64);
        field("episodes", s.episodes as u64, want.episodes as u64);
        field("maps", s.maps as u64, want.maps as u64);
        field("skipped_snapshots", s.skipped_snapshots as u64, want.skipped_snapshots as u64);
        field("bytes", s.bytes, want.bytes);
        if !wrong.is_empty() {
            return Some(format!("{}; {FIX}", wrong.join(", ")));
        }
        None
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
    /// Opens `root/manifest.json` and checks it: its format, plain shard file names and its
    /// consistency ([`Manifest::check`]).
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
        manifest.check(&path)?;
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
        let src = self.scene_source(s)?;
        let scene = crate::scene::load(&src, vocab, &crate::scene::LoadOptions::default())?;
        Ok((src, scene))
    }

    /// Where scene `s` of the manifest was read from (its files, nothing loaded).
    pub fn scene_source(&self, s: &SceneEntry) -> Result<crate::scene::SceneSource> {
        let source = if Path::new(&s.source).is_relative() { self.root.join(&s.source) } else { PathBuf::from(&s.source) };
        crate::scene::source::discover(&source)?.into_iter().next().ok_or_else(|| Error::format(&source, "no scene here"))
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

    /// Whether the folder has a [`CHECKSUMS`] file (datasets written before it existed have not).
    pub fn has_checksums(&self) -> bool {
        self.root.join(CHECKSUMS).exists()
    }

    /// Checks the manifest's consistency ([`Manifest::check`]), the vocabulary hash,
    /// `config.json` against the manifest, every file against [`CHECKSUMS`] (when present) and
    /// every record's CRC32 and decoding; returns the records.
    pub fn verify(&self) -> Result<usize> {
        let path = self.root.join("manifest.json");
        self.manifest.check(&path)?;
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

/// One sample's maps as safetensors bytes (`ovexp-data sample`): `obstacle`, `explored`
/// `[M, M]`, `semantic` `[N, M, M]` (input snapshot `snapshot` of episode `episode`) and
/// `ground_truth` `[N, M, M]`, U8, with metadata `scene`, `step`, `categories` (JSON list).
pub fn sample_safetensors(ds: &Dataset, episode: usize, snapshot: usize) -> Result<Vec<u8>> {
    use safetensors::Dtype;
    let maps = ds.read_episode(episode)?;
    if snapshot + 1 >= maps.snapshots.len() {
        return Err(Error::Config(format!("episode {episode} has {} input snapshots, not {}", maps.snapshots.len().saturating_sub(1), snapshot + 1)));
    }
    let map = &maps.snapshots[snapshot];
    let (m, n) = (map.frame.size, map.categories);
    // dense (N + 2) × M × M: obstacle, explored, then the category planes
    let (dense, gt) = (map.to_dense(), maps.ground_truth.to_dense());
    let plane = m * m;
    let tensors = [
        ("obstacle", Dtype::U8, vec![m, m], &dense[..plane]),
        ("explored", Dtype::U8, vec![m, m], &dense[plane..2 * plane]),
        ("semantic", Dtype::U8, vec![n, m, m], &dense[2 * plane..]),
        ("ground_truth", Dtype::U8, vec![n, m, m], &gt[2 * plane..]),
    ];
    let e = &ds.manifest.episodes[episode];
    let meta: std::collections::HashMap<String, String> = [
        ("scene".to_string(), e.scene.clone()),
        ("step".to_string(), maps.steps[snapshot].to_string()),
        ("categories".to_string(), serde_json::to_string(&ds.manifest.vocab.categories).expect("serialise")),
    ]
    .into_iter()
    .collect();
    Ok(crate::io::safetensors_bytes(&tensors, Some(meta)))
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

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(id: &str, ok: bool) -> SceneEntry {
        let status = if ok { "ok" } else { "failed" };
        SceneEntry { id: id.into(), split: "train".into(), source: String::new(), status: status.into(), error: None, shard: ok.then(|| format!("{id}.shard")), navigable_m2: 1.0, storeys: Vec::new() }
    }

    fn episode(scene: &str, episode: u32, offset: u64, length: u64) -> EpisodeEntry {
        EpisodeEntry {
            scene: scene.into(),
            episode,
            seed: 0,
            start: Pose { x: 0.0, z: 0.0, heading: 0.0 },
            shard: format!("{scene}.shard"),
            offset,
            length,
            crc32: 0,
            steps: vec![25, 50],
            skipped_snapshots: 1,
            explored_cells_final: 0,
            floor_coverage: 0.0,
            storey: 0,
            floor_height: 0.0,
        }
    }

    /// Two ok scenes of two records each and a failed scene without shard or episodes.
    fn manifest() -> Manifest {
        let vocab = VocabInfo { name: "v".into(), hash: "h".into(), other: "other".into(), categories: vec![] };
        let mut m = Manifest {
            format: MANIFEST_FORMAT.into(),
            format_version: MANIFEST_VERSION,
            generator: "test".into(),
            config: serde_json::Value::Null,
            vocab,
            part: None,
            scenes: vec![scene("a", true), scene("b", true), scene("c", false)],
            episodes: vec![episode("a", 0, 0, 10), episode("a", 1, 10, 5), episode("b", 1, 7, 3), episode("b", 0, 0, 7)],
            summary: DatasetSummary::default(),
        };
        m.summarize();
        m
    }

    #[test]
    fn a_consistent_manifest_passes_and_each_inconsistency_names_its_entry() {
        let path = Path::new("ds/manifest.json");
        manifest().check(path).unwrap();
        let cases: Vec<(fn(&mut Manifest), &str)> = vec![
            (|m| m.episodes[2].scene = "x".into(), "episode record 2 (x #1) names scene \"x\", which is not in scenes"),
            (|m| m.scenes[1].status = "failed".into(), "episode record 2 (b #1) belongs to scene b, whose status is \"failed\""),
            (|m| m.episodes[0].shard = "b.shard".into(), "episode record 0 (a #0) is stored in shard \"b.shard\", but its scene a names shard \"a.shard\""),
            (|m| m.episodes[3].episode = 1, "episode records 2 and 3 are both episode #1 of scene b"),
            (|m| m.scenes.push(scene("c", false)), "scene c is listed twice in scenes (entries 2 and 3)"),
            (|m| m.scenes[2].shard = Some("a.shard".into()), "scenes a and c both name shard \"a.shard\""),
            (|m| m.episodes[1].offset = 9, "episode records 0 (a #0, bytes 0..10) and 1 (a #1, bytes 9..14) overlap in shard \"a.shard\""),
            (|m| m.episodes[1].offset = u64::MAX, "episode record 1 (a #1): offset 18446744073709551615 + length 5 is past any file"),
            (|m| m.summary.maps = 3, "summary.maps is 3, the entries add up to 4"),
            (|m| m.summary.skipped_snapshots = 0, "summary.skipped_snapshots is 0, the entries add up to 4"),
            (|m| m.summary.bytes += 1, "summary.bytes is 26, the entries add up to 25"),
            (|m| m.summary.scenes_failed = 0, "summary.scenes_failed is 0, the entries add up to 1"),
        ];
        for (edit, says) in cases {
            let mut m = manifest();
            edit(&mut m);
            let e = m.check(path).unwrap_err().to_string();
            assert!(e.starts_with("ds/manifest.json: ") && e.contains(says) && e.contains("regenerate"), "want {says:?}: {e}");
        }
        // a zero-length range inside another record is no overlap (its decoding fails instead),
        // and records need not be in shard order
        let mut m = manifest();
        m.episodes[1].length = 0;
        m.episodes[1].offset = 3;
        m.summarize();
        m.check(path).unwrap();
    }
}
