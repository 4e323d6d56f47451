//! Finding scenes on disk: a scene folder, a `.semantic.glb` path, or an HM3DSem-style dataset
//! root with `{train,val,minival,test,example}/NNNNN-XXXXXXXXXXX/` folders.

use std::fs;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Split folder names recognised under a dataset root, in listing order.
pub const SPLITS: [&str; 5] = ["train", "val", "minival", "test", "example"];

/// One scene's files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SceneSource {
    /// Scene id, e.g. `TEEsavR23oF` (the GLB stem before `.semantic.glb`).
    pub id: String,
    /// Folder name, e.g. `00800-TEEsavR23oF` (the id if the folder is named otherwise).
    pub folder: String,
    /// Split folder the scene was found under, if any.
    pub split: Option<String>,
    pub glb: PathBuf,
    pub txt: PathBuf,
}

impl SceneSource {
    /// The scene whose GLB is `glb`; the descriptor is the sibling `<id>.semantic.txt`.
    pub fn from_glb(glb: &Path) -> Result<Self> {
        let name = glb.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let id = name.strip_suffix(".semantic.glb").ok_or_else(|| Error::format(glb, "expected a file named <scene>.semantic.glb"))?.to_string();
        let dir = glb.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
        let folder = dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| id.clone());
        let split = dir.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned()).filter(|s| SPLITS.contains(&s.as_str()));
        Ok(SceneSource { txt: dir.join(format!("{id}.semantic.txt")), glb: glb.to_path_buf(), id, folder, split })
    }
}

/// Lists the scenes at `path` (see the module docs), sorted by split then folder name.
/// Errors if `path` does not exist or holds no scene.
pub fn discover(path: &Path) -> Result<Vec<SceneSource>> {
    let meta = fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.is_file() {
        return Ok(vec![SceneSource::from_glb(path)?]);
    }
    if let Some(s) = scene_in_folder(path)? {
        return Ok(vec![s]);
    }
    let mut out = Vec::new();
    let mut roots: Vec<PathBuf> = SPLITS.iter().map(|s| path.join(s)).filter(|p| p.is_dir()).collect();
    if roots.is_empty() {
        roots.push(path.to_path_buf()); // a folder of scene folders
    }
    for root in roots {
        let mut dirs: Vec<PathBuf> = fs::read_dir(&root).map_err(|e| Error::io(&root, e))?.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_dir()).collect();
        dirs.sort();
        for d in dirs {
            if let Some(s) = scene_in_folder(&d)? {
                out.push(s);
            }
        }
    }
    if out.is_empty() {
        return Err(Error::format(path, "no scene found: expected a <scene>.semantic.glb, a folder holding one, or a dataset root with train/val/minival scene folders"));
    }
    Ok(out)
}

fn scene_in_folder(dir: &Path) -> Result<Option<SceneSource>> {
    let mut glbs: Vec<PathBuf> = fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.to_string_lossy().ends_with(".semantic.glb"))
        .collect();
    glbs.sort();
    match glbs.len() {
        0 => Ok(None),
        1 => SceneSource::from_glb(&glbs[0]).map(Some),
        n => Err(Error::format(dir, format!("{n} .semantic.glb files in one scene folder; keep one per folder"))),
    }
}
