//! `ovexp-train export`: the prepared samples `fit` trains on, written as plain safetensors for
//! other frameworks (PyTorch: `scripts/torch_train.py`) — the same batches in the same order,
//! with the same crops, augmentation draws, goals and targets, so an independent trainer can be
//! compared step for step with ours.
//!
//! Layout of `OUT/`:
//! - `export.json` — format id, the training config, category names, crop, counts, the
//!   schedule's total steps;
//! - `table.safetensors` — `classes` `[K, C]` f32: the text embeddings of the N categories then
//!   `other` (row `k` is class `k` of the class weights and the goal embedding of category `k`);
//! - `train/step-NNNNNN.safetensors`, one per training step, and `val/batch-NNNN.safetensors`
//!   (centre crops, no augmentation), each holding a batch of `n` samples:
//!   `planes` `[n, 2, c, c]` f32 (obstacle, explored), `target` `[n, c, c]` f32, `goal` `[n]`
//!   i64 (a class index), and the class weights as COO entries: `entry_offsets` `[n + 1]` i64,
//!   `entry_pixel` `[E]` i64 (row-major in the crop), `entry_class` `[E]` i64, `entry_weight`
//!   `[E]` f32. Densified, `S[b, 2 + k, p] = weight` gives the `[n, K + 2, c, c]` input of the
//!   reference model's `forward_folded(S, table[goal], table)`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use safetensors::Dtype;
use serde::Serialize;

use super::data::{Prepared, SampleSetup, prepare};
use super::{TrainConfig, epoch_batches, training_samples, validate, validation_batches};
use crate::embed::EmbeddingTable;
use crate::store::{Dataset, SampleRef};
use crate::vocab::Vocabulary;
use crate::{Error, Result};

/// Format id written into `export.json`.
pub const FORMAT: &str = "ovexp-train-export-1";

/// `ovexp-train export` options.
#[derive(Debug, Clone)]
pub struct ExportJob {
    pub config: TrainConfig,
    pub out: PathBuf,
    /// Training steps to export (default: the whole schedule, every epoch).
    pub steps: Option<usize>,
    pub progress: bool,
}

/// What an export wrote.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ExportReport {
    pub train_steps: usize,
    pub train_samples: usize,
    pub val_batches: usize,
    pub val_samples: usize,
    pub bytes: u64,
}

/// Runs the export (see the module docs).
pub fn export(job: &ExportJob, vocab: &Vocabulary) -> Result<ExportReport> {
    let cfg = &job.config;
    let ds = Dataset::open(&cfg.data.dir)?;
    ds.require_vocabulary(vocab)?;
    let table = EmbeddingTable::load(&cfg.data.table)?;
    let setup = validate(cfg, &ds, &table, vocab)?;
    if cfg.data.goal_noise > 0.0 {
        return Err(Error::Config(format!(
            "data.goal_noise = {} perturbs the goal embeddings, which an export stores as goal ids: export with data.goal_noise = 0 and add the noise in the PyTorch trainer",
            cfg.data.goal_noise
        )));
    }
    if cfg.data.features.is_on() {
        return Err(Error::Config(
            "[data.features] redraws the class features every batch, and an export stores one class table: export without [data.features] and redraw the table's rows in the PyTorch trainer".into(),
        ));
    }
    let names = ds.manifest.vocab.categories.clone();
    let classes = crate::embed::langmap::class_table(&table, &names, &ds.manifest.vocab.other)?;
    let train = training_samples(cfg, &ds)?;
    let val = ds.samples(Some("val"));
    let steps_per_epoch = train.len().div_ceil(cfg.optim.batch_size);
    let total = steps_per_epoch * cfg.optim.epochs;
    let steps = job.steps.unwrap_or(total).min(total);
    for sub in ["train", "val"] {
        let d = job.out.join(sub);
        std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    }
    let mut report = ExportReport::default();
    let k = names.len() + 1;
    report.bytes += write(&job.out.join("table.safetensors"), &[("classes", Dtype::F32, vec![k, table.dim], f32_bytes(&classes))])?;
    let (c, exclude) = (cfg.model.crop, &setup);
    let mut step = 0;
    'epochs: for epoch in 0..cfg.optim.epochs {
        for batch in epoch_batches(cfg, &train, epoch) {
            if step >= steps {
                break 'epochs;
            }
            let samples = prepare_batch(&ds, &batch, cfg, exclude)?;
            report.train_samples += samples.len();
            report.bytes += write_batch(&job.out.join("train").join(format!("step-{step:06}.safetensors")), &samples, c)?;
            step += 1;
            if job.progress && step % 50 == 0 {
                eprintln!("export: {step}/{steps} training steps");
            }
        }
    }
    report.train_steps = step;
    let (vcfg, vbatches) = validation_batches(cfg, &val);
    for (i, batch) in vbatches.iter().enumerate() {
        let samples = prepare_batch(&ds, batch, &vcfg, exclude)?;
        report.val_samples += samples.len();
        report.bytes += write_batch(&job.out.join("val").join(format!("batch-{i:04}.safetensors")), &samples, c)?;
    }
    report.val_batches = vbatches.len();
    let meta = serde_json::json!({
        "format": FORMAT,
        "config": cfg,
        "categories": names,
        "other": ds.manifest.vocab.other,
        "crop": c,
        "classes": k,
        "embed_dim": table.dim,
        "encoder": table.encoder,
        "steps_per_epoch": steps_per_epoch,
        "total_steps": total,
        "train_steps": report.train_steps,
        "val_batches": report.val_batches,
        "dataset": ds.root.display().to_string(),
    });
    crate::io::write_atomic(&job.out.join("export.json"), &serde_json::to_vec_pretty(&meta).expect("JSON values serialise"))?;
    Ok(report)
}

/// The prepared samples of one batch, exactly as `fit` prepares them.
pub fn prepare_batch(ds: &Dataset, batch: &[(SampleRef, u64)], cfg: &TrainConfig, setup: &SampleSetup) -> Result<Vec<Prepared>> {
    batch
        .par_iter()
        .map(|&(s, seed)| {
            let maps = ds.read_episode(s.episode)?;
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            Ok(prepare(&maps, s, &cfg.model, &cfg.data, &setup.excluded, setup.cell_rooms(ds, s, &maps).as_ref(), &mut rng))
        })
        .collect()
}

fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn i64_bytes(v: impl IntoIterator<Item = i64>) -> Vec<u8> {
    v.into_iter().flat_map(|x| x.to_le_bytes()).collect()
}

fn write(path: &Path, tensors: &[(&str, Dtype, Vec<usize>, Vec<u8>)]) -> Result<u64> {
    let views: Vec<(String, safetensors::tensor::TensorView)> = tensors
        .iter()
        .map(|(n, d, shape, b)| Ok((n.to_string(), safetensors::tensor::TensorView::new(*d, shape.clone(), b).map_err(|e| Error::format(path, format!("tensor {n}: {e}")))?)))
        .collect::<Result<_>>()?;
    let meta: HashMap<String, String> = [("format".to_string(), FORMAT.to_string())].into();
    let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| Error::format(path, format!("cannot serialise: {e}")))?;
    crate::io::write_atomic(path, &bytes)?;
    Ok(bytes.len() as u64)
}

fn write_batch(path: &Path, samples: &[Prepared], crop: usize) -> Result<u64> {
    let n = samples.len();
    let planes: Vec<f32> = samples.iter().flat_map(|s| s.planes.iter().copied()).collect();
    let target: Vec<f32> = samples.iter().flat_map(|s| s.target.iter().copied()).collect();
    let mut offsets = vec![0i64];
    for s in samples {
        offsets.push(offsets.last().copied().unwrap_or(0) + s.entries.len() as i64);
    }
    let entries = || samples.iter().flat_map(|s| s.entries.iter());
    let e = offsets[n] as usize;
    write(
        path,
        &[
            ("planes", Dtype::F32, vec![n, 2, crop, crop], f32_bytes(&planes)),
            ("target", Dtype::F32, vec![n, crop, crop], f32_bytes(&target)),
            ("goal", Dtype::I64, vec![n], i64_bytes(samples.iter().map(|s| s.goal as i64))),
            ("entry_offsets", Dtype::I64, vec![n + 1], i64_bytes(offsets.iter().copied())),
            ("entry_pixel", Dtype::I64, vec![e], i64_bytes(entries().map(|x| x.0 as i64))),
            ("entry_class", Dtype::I64, vec![e], i64_bytes(entries().map(|x| x.1 as i64))),
            ("entry_weight", Dtype::F32, vec![e], f32_bytes(&entries().map(|x| x.2).collect::<Vec<f32>>())),
        ],
    )
}

/// Reads an exported batch back (the inverse of the writer; for tests and Rust consumers).
pub fn read_batch(path: &Path) -> Result<Vec<Prepared>> {
    let bytes = crate::io::read(path)?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| Error::format(path, format!("not a safetensors file: {e}; is it truncated?")))?;
    let get = |name: &str, dtype: Dtype| {
        let t = st.tensor(name).map_err(|_| Error::format(path, format!("missing tensor {name}")))?;
        if t.dtype() != dtype {
            return Err(Error::format(path, format!("tensor {name} is {:?}, expected {dtype:?}", t.dtype())));
        }
        Ok((t.shape().to_vec(), t.data().to_vec()))
    };
    let f32s = |b: &[u8]| crate::io::f32_from_le(b);
    let i64s = |b: &[u8]| b.chunks_exact(8).map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes"))).collect::<Vec<i64>>();
    let (shape, planes) = get("planes", Dtype::F32)?;
    let [n, 2, c, c2] = shape[..] else { return Err(Error::format(path, format!("planes has shape {shape:?}, expected [n, 2, c, c]"))) };
    if c != c2 {
        return Err(Error::format(path, "planes are not square"));
    }
    let (planes, target) = (f32s(&planes), f32s(&get("target", Dtype::F32)?.1));
    let (goal, offsets) = (i64s(&get("goal", Dtype::I64)?.1), i64s(&get("entry_offsets", Dtype::I64)?.1));
    let (pixel, class, weight) = (i64s(&get("entry_pixel", Dtype::I64)?.1), i64s(&get("entry_class", Dtype::I64)?.1), f32s(&get("entry_weight", Dtype::F32)?.1));
    let e = pixel.len();
    if planes.len() != n * 2 * c * c || target.len() != n * c * c || goal.len() != n || offsets.len() != n + 1 || class.len() != e || weight.len() != e {
        return Err(Error::format(path, "tensor sizes disagree with each other"));
    }
    let mut out = Vec::with_capacity(n);
    for b in 0..n {
        let (lo, hi) = (offsets[b], offsets[b + 1]);
        if lo < 0 || hi < lo || hi as usize > e {
            return Err(Error::format(path, format!("entry_offsets [{lo}, {hi}) of sample {b} are out of range")));
        }
        let (lo, hi) = (lo as usize, hi as usize);
        out.push(Prepared {
            planes: planes[b * 2 * c * c..(b + 1) * 2 * c * c].to_vec(),
            entries: (lo..hi).map(|i| (pixel[i] as u32, class[i] as u16, weight[i])).collect(),
            target: target[b * c * c..(b + 1) * c * c].to_vec(),
            goal: goal[b] as u16,
            rooms: Vec::new(),
        });
    }
    Ok(out)
}
