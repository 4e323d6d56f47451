//! A run folder (`fit --out`) and resuming it: what belongs to a run ([`RUN_FILES`]), refusing or
//! clearing a folder that holds one, the run's `config.json`, and the resume state written at
//! every epoch's end (`resume/state.json`: model, optimiser, patch-kernel moments, counters).

use std::path::{Path, PathBuf};

use burn::optim::ModuleOptimizer;
use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::{TrainConfig, curves};
use crate::embed::EmbeddingTable;
use crate::model::patch_kernel::PatchKernel;
use crate::model::{GoalPredictor, ModelConfig, checkpoint};
use crate::store::{Dataset, SampleRef};
use crate::{Error, Result};

/// Parameter ids in module order (the optimizer's state is keyed by them).
struct IdCollector(Vec<u64>);
impl burn::module::ModuleVisitor for IdCollector {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        self.0.push(param.id.val());
    }
}

/// Gives parameters the ids recorded in a resume state, in module order.
struct IdSetter(std::vec::IntoIter<u64>);
impl burn::module::ModuleMapper for IdSetter {
    fn map_float<const D: usize>(&mut self, mut param: burn::module::Param<Tensor<D>>) -> burn::module::Param<Tensor<D>> {
        if let Some(id) = self.0.next() {
            param.id = burn::module::ParamId::from(id);
        }
        param
    }
}

/// `out/resume/state.json`: where an interrupted run continues from (an epoch boundary).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct ResumeState {
    /// Epochs completed.
    pub(super) epochs_done: usize,
    pub(super) step: usize,
    pub(super) best: f64,
    pub(super) first_loss: f64,
    pub(super) samples: usize,
    /// Parameter ids in module order, so the saved optimizer state matches the reloaded model.
    pub(super) param_ids: Vec<u64>,
    pub(super) config: serde_json::Value,
    /// AdamW steps of the host patch-embedding kernel (its moments are in `patch_adam.safetensors`).
    #[serde(default)]
    pub(super) patch_kernel_time: Option<i32>,
    /// The folder under `resume/` holding this state's model and optimizer (`epoch-NNN`; empty:
    /// `resume/` itself, as written before 0.1). `state.json` is written last, so a run killed
    /// while saving resumes from the previous, complete state.
    #[serde(default)]
    pub(super) dir: String,
}

impl ResumeState {
    /// The folder holding this state's model, optimizer and patch-kernel moments.
    fn folder(&self, resume_dir: &Path) -> PathBuf {
        resume_dir.join(&self.dir)
    }

    /// The model as saved, its parameters given the recorded ids (the optimizer's state is keyed
    /// by them).
    pub(super) fn load_model(&self, resume_dir: &Path, cfg: &ModelConfig, device: &Device) -> Result<GoalPredictor> {
        use burn::module::Module;
        Ok(checkpoint::load(&self.folder(resume_dir).join("model.safetensors"), cfg, device)?.map(&mut IdSetter(self.param_ids.clone().into_iter())))
    }

    /// `optim` with the saved optimizer state.
    pub(super) fn load_optimizer(&self, resume_dir: &Path, optim: ModuleOptimizer) -> Result<ModuleOptimizer> {
        let op = self.folder(resume_dir).join("optimizer.bpk");
        optim.load(&op).map_err(|e| Error::format(&op, format!("cannot read the optimizer state: {e:?}")))
    }

    /// Gives the host patch kernel its saved AdamW moments and step count; an error for a state
    /// written without the kernel (a GPU run).
    pub(super) fn load_kernel(&self, resume_dir: &Path, kernel: &mut PatchKernel) -> Result<()> {
        let time =
            self.patch_kernel_time.ok_or_else(|| Error::format(resume_dir.join("state.json"), "this resume state was written by a GPU run; resume it with the same --device"))?;
        load_kernel_moments(kernel, &self.folder(resume_dir).join("patch_adam.safetensors"), time)
    }
}

/// The resume state in `resume_dir` (`None`, with a note, when no epoch finished yet); an
/// unreadable state or one of another config is an error.
pub(super) fn read_resume_state(resume_dir: &Path, cfg_json: &serde_json::Value) -> Result<Option<ResumeState>> {
    let sp = resume_dir.join("state.json");
    if !sp.exists() {
        // killed before its first epoch ended: there is nothing to resume
        eprintln!("fit: no resume state in {} (no epoch finished yet); starting from the beginning", resume_dir.display());
        return Ok(None);
    }
    let st: ResumeState = serde_json::from_str(&crate::io::read_text(&sp)?).map_err(|e| Error::format(&sp, format!("not a resume state: {e}")))?;
    if &st.config != cfg_json {
        return Err(Error::format(&sp, "the run was started with a different config; resume with the same config or start a new --out"));
    }
    Ok(Some(st))
}

/// What a run folder holds (`fit --out`): the files [`fit`](fn@super::fit) writes, the checkpoints
/// `epoch-*.safetensors` and the `resume/` folder.
pub const RUN_FILES: [&str; 7] = ["config.json", "metrics.jsonl", curves::STEP_LOSSES, curves::CURVES, "last.safetensors", "best.safetensors", "resume"];

/// The entries of `out` that belong to a run ([`RUN_FILES`] and `epoch-*.safetensors`), sorted.
pub fn run_entries(out: &Path) -> Result<Vec<String>> {
    let mut found = Vec::new();
    let rd = match std::fs::read_dir(out) {
        Ok(rd) => rd,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(found),
        Err(e) => return Err(Error::io(out, e)),
    };
    for e in rd {
        let name = e.map_err(|e| Error::io(out, e))?.file_name().to_string_lossy().into_owned();
        if RUN_FILES.contains(&name.as_str()) || (name.starts_with("epoch-") && name.ends_with(".safetensors")) {
            found.push(name);
        }
    }
    found.sort();
    Ok(found)
}

/// Refuses an `out` that already holds a run unless `resume` (continue it) or `overwrite`
/// (its run entries are removed first; other files stay). `recorded` is this run's `train`
/// config as `config.json` records it: a `resume` without a resume state (the run stopped
/// before an epoch finished, or an older ovexp wrote it) restarts from the beginning only
/// when the folder's run had that same config, so that no checkpoint of another config stays.
pub(super) fn prepare_run_folder(out: &Path, resume: bool, overwrite: bool, recorded: &serde_json::Value) -> Result<()> {
    if resume && overwrite {
        return Err(Error::Config("--resume continues the run in --out and --overwrite removes it: give one of them".into()));
    }
    let found = run_entries(out)?;
    if found.is_empty() {
        return Ok(());
    }
    if resume {
        if out.join("resume").join("state.json").exists() {
            return Ok(()); // the state's own config check follows
        }
        let cfg_path = out.join("config.json");
        let same = crate::io::read_text(&cfg_path).ok().and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok()).is_some_and(|m| m.get("train") == Some(recorded));
        if !same {
            return Err(Error::format(
                out,
                format!(
                    "--resume: nothing to resume here (no resume/state.json) and the run in it ({}) was not started with this config; pass --overwrite to replace it or choose another --out",
                    found.join(", ")
                ),
            ));
        }
        return Ok(());
    }
    if !overwrite {
        let shown = if found.len() > 6 { format!("{}, … ({} entries)", found[..6].join(", "), found.len()) } else { found.join(", ") };
        return Err(Error::format(out, format!("this folder already holds a run ({shown}); pass --resume to continue it, --overwrite to replace it, or choose another --out")));
    }
    for name in found {
        let p = out.join(&name);
        let r = if p.is_dir() { std::fs::remove_dir_all(&p) } else { std::fs::remove_file(&p) };
        r.map_err(|e| Error::io(&p, e))?;
    }
    Ok(())
}

/// `cfg` as the run's `config.json` records it: with absolute paths.
pub(super) fn recorded_config(cfg: &TrainConfig) -> Result<TrainConfig> {
    let mut recorded = cfg.clone();
    recorded.data.dir = absolute(&cfg.data.dir)?;
    recorded.data.table = absolute(&cfg.data.table)?;
    Ok(recorded)
}

/// The ids of the scenes whose maps a run trains on (the samples' scenes), sorted: recorded in
/// the run's `config.json` so that `ovexp-eval` can refuse to score them as held out.
pub fn trained_scene_ids(ds: &Dataset, train: &[SampleRef]) -> Vec<String> {
    let set: std::collections::BTreeSet<&str> = train.iter().map(|s| ds.manifest.episodes[s.episode].scene.as_str()).collect();
    set.into_iter().map(String::from).collect()
}

/// Writes the run's `config.json` (model and train configs, the dataset's vocabulary and
/// generation config, the scenes trained on, the encoder and table hash). It records absolute
/// paths, so `ovexp-eval` finds the dataset and table from any folder.
/// `recorded` is `cfg` with absolute paths ([`recorded_config`]).
pub(super) fn write_run_config(out: &Path, cfg: &TrainConfig, recorded: &TrainConfig, ds: &Dataset, table: &EmbeddingTable, train_scenes: &[String]) -> Result<()> {
    let meta = serde_json::json!({
        "model": cfg.model, "train": recorded, "vocab": ds.manifest.vocab, "encoder": table.encoder,
        "table_weights_sha256": table.weights_sha256, "generator": concat!("ovexp ", env!("CARGO_PKG_VERSION")),
        "data_generation": ds.manifest.config, "train_scenes": train_scenes,
    });
    crate::io::write_atomic(&out.join("config.json"), &serde_json::to_vec_pretty(&meta).expect("JSON values serialise"))
}

/// At an epoch boundary: records what a resumed run needs (model, optimizer, patch-kernel
/// moments, counters) into a fresh folder `resume/<counters.dir>`, committed by `state.json`
/// (written last, atomically); older states are removed.
pub(super) fn save_resume_state(resume_dir: &Path, mut st: ResumeState, model: &GoalPredictor, optim: &ModuleOptimizer, kernel: Option<&PatchKernel>) -> Result<()> {
    let dir = st.dir.clone();
    let state_dir = resume_dir.join(&dir);
    std::fs::create_dir_all(&state_dir).map_err(|e| Error::io(&state_dir, e))?;
    checkpoint::save(&model, &state_dir.join("model.safetensors"))?;
    let tmp = state_dir.join(".optimizer.bpk.tmp");
    optim.save(&tmp).map_err(|e| Error::format(&tmp, format!("cannot write the optimizer state: {e:?}")))?;
    std::fs::rename(&tmp, state_dir.join("optimizer.bpk")).map_err(|e| Error::io(&state_dir, e))?;
    use burn::module::Module;
    let mut ids = IdCollector(Vec::new());
    model.visit(&mut ids);
    if let Some(k) = kernel {
        save_kernel_moments(k, &state_dir.join("patch_adam.safetensors"))?;
    }
    st.param_ids = ids.0;
    crate::io::write_atomic(&resume_dir.join("state.json"), &serde_json::to_vec_pretty(&st).expect("serialise"))?;
    // older states are superseded (and files of the pre-0.1 layout)
    for e in std::fs::read_dir(&resume_dir).map_err(|e| Error::io(&resume_dir, e))?.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name != dir && name != "state.json" {
            let _ = if e.path().is_dir() { std::fs::remove_dir_all(e.path()) } else { std::fs::remove_file(e.path()) };
        }
    }
    Ok(())
}

fn save_kernel_moments(kernel: &PatchKernel, path: &Path) -> Result<()> {
    let shape = vec![kernel.weight.len()];
    let tensors = [("moment_1", shape.clone(), kernel.moment_1.as_slice()), ("moment_2", shape, kernel.moment_2.as_slice())];
    crate::io::write_atomic(path, &crate::io::f32_safetensors(&tensors, None))
}

fn load_kernel_moments(kernel: &mut PatchKernel, path: &Path, time: i32) -> Result<()> {
    let bytes = crate::io::read(path)?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| Error::format(path, format!("not a safetensors file: {e}; is it truncated?")))?;
    for (name, dst) in [("moment_1", &mut kernel.moment_1), ("moment_2", &mut kernel.moment_2)] {
        let t = st.tensor(name).map_err(|_| Error::format(path, format!("missing tensor {name}")))?;
        if t.dtype() != safetensors::Dtype::F32 || t.shape() != [dst.len()] {
            return Err(Error::format(path, format!("tensor {name} is {:?} {:?}, the model needs F32 [{}]", t.dtype(), t.shape(), dst.len())));
        }
        *dst = crate::io::f32_from_le(t.data());
    }
    kernel.time = time;
    Ok(())
}

/// `path` made absolute (symlinks resolved where it exists).
fn absolute(path: &Path) -> Result<PathBuf> {
    std::fs::canonicalize(path).or_else(|_| std::path::absolute(path)).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A folder holding a run is refused unless resumed or overwritten; `--overwrite` removes the
    /// run's entries only, and `--resume` without a state needs the folder's run to have this
    /// config.
    #[test]
    fn a_folder_holding_a_run_is_refused_unless_resumed_or_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path();
        let recorded = serde_json::json!({"optim": {"lr": 0.1}});
        prepare_run_folder(out, false, false, &recorded).unwrap();
        for name in ["last.safetensors", "epoch-003.safetensors", "notes.txt"] {
            std::fs::write(out.join(name), b"x").unwrap();
        }
        std::fs::write(out.join("config.json"), serde_json::to_vec(&serde_json::json!({"train": recorded})).unwrap()).unwrap();
        assert_eq!(run_entries(out).unwrap(), ["config.json", "epoch-003.safetensors", "last.safetensors"]);
        let e = prepare_run_folder(out, false, false, &recorded).unwrap_err().to_string();
        assert!(e.contains("already holds a run") && e.contains("epoch-003.safetensors"), "{e}");
        assert!(prepare_run_folder(out, true, true, &recorded).is_err());
        prepare_run_folder(out, true, false, &recorded).unwrap();
        let e = prepare_run_folder(out, true, false, &serde_json::json!({"optim": {"lr": 0.2}})).unwrap_err().to_string();
        assert!(e.contains("nothing to resume"), "{e}");
        prepare_run_folder(out, false, true, &recorded).unwrap();
        assert!(run_entries(out).unwrap().is_empty());
        assert!(out.join("notes.txt").exists());
    }
}
