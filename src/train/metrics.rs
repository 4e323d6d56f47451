//! Validation during training and what a run records of it: the validation loss, average
//! precision against chance and the room head's accuracy ([`evaluate`]), and the records of
//! `metrics.jsonl` (one per epoch, and one per `optim.eval_every` steps).

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};

use super::TrainConfig;
use super::batch::{block_centres, kernel_tokens, load_batch, validation_batches};
use super::data;
use super::loss::{TargetStats, bce_with_logits};
use crate::embed::EmbeddingTable;
use crate::model::GoalPredictor;
use crate::model::patch_kernel::PatchKernel;
use crate::store::{Dataset, SampleRef};
use crate::{Error, Result};

/// One epoch's metrics (a line of `metrics.jsonl`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct EpochMetrics {
    pub(super) epoch: usize,
    pub(super) step: usize,
    pub(super) train_loss: f64,
    /// [`base_rate_loss`](super::base_rate_loss) of the epoch's training targets.
    #[serde(default)]
    pub(super) train_base_rate_loss: Option<f64>,
    /// The least loss reachable on them (their mean entropy).
    #[serde(default)]
    pub(super) train_floor_loss: Option<f64>,
    pub(super) val_loss: Option<f64>,
    /// Mean average precision of the validation predictions over the cells unexplored at
    /// input time (all cells for the `visible_*` copy tasks), samples with a target only.
    #[serde(default)]
    pub(super) val_ap: Option<f64>,
    /// The AP a random ranking of the same cells expects (the fraction that are targets).
    #[serde(default)]
    pub(super) val_chance_ap: Option<f64>,
    /// `model.room_head`: the share of labelled pixels unexplored at input time whose room type
    /// the head ranks first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) val_room_accuracy: Option<f64>,
    /// The most common room type's share of the same pixels (what naming it everywhere scores).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) val_room_majority: Option<f64>,
    pub(super) lr: f64,
    pub(super) samples_per_s: f64,
    pub(super) seconds: f64,
}

impl EpochMetrics {
    /// The record after `step`: mean train loss of the epoch so far, its targets' reference
    /// losses, and the validation scores when validation ran.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(epoch: usize, step: usize, losses: &[f64], targets: TargetStats, val: Option<ValScores>, lr: f64, samples_per_s: f64, seconds: f64) -> Self {
        EpochMetrics {
            epoch,
            step,
            train_loss: losses.iter().sum::<f64>() / losses.len().max(1) as f64,
            train_base_rate_loss: Some(targets.base_rate_loss()),
            train_floor_loss: Some(targets.floor_loss()),
            val_loss: val.map(|v| v.loss),
            val_ap: val.and_then(|v| v.ap),
            val_chance_ap: val.and_then(|v| v.chance_ap),
            val_room_accuracy: val.and_then(|v| v.room_accuracy),
            val_room_majority: val.and_then(|v| v.room_majority),
            lr,
            samples_per_s,
            seconds,
        }
    }
}

/// Validation scores of one epoch.
#[derive(Debug, Clone, Copy)]
pub(super) struct ValScores {
    pub(super) loss: f64,
    pub(super) ap: Option<f64>,
    pub(super) chance_ap: Option<f64>,
    /// The room head's accuracy on labelled pixels unexplored at input time (`model.room_head`).
    pub(super) room_accuracy: Option<f64>,
    /// The most common room type's share of those pixels: the accuracy of always naming it.
    pub(super) room_majority: Option<f64>,
}

impl ValScores {
    /// The scores as a progress line shows them: `val loss L AP A (chance C)`, and the room
    /// head's accuracy when it has one.
    pub(super) fn summary(&self) -> String {
        format!(
            "val loss {:.5} AP {} (chance {}){}",
            self.loss,
            self.ap.map_or("–".into(), |a| format!("{a:.4}")),
            self.chance_ap.map_or("–".into(), |a| format!("{a:.4}")),
            self.room_accuracy.map_or(String::new(), |a| format!(" room types {a:.3} (majority {:.3})", self.room_majority.unwrap_or(0.0)))
        )
    }
}

/// Mean average precision and chance AP over the samples of a batch that hold a target:
/// `logits`, `target` `[n, c²]`, `explored` `[n, c²]` (cells with `explored > 0` are left out
/// unless `all_cells`). Returns sums and the count of samples scored.
fn batch_ap(logits: &[f32], target: &[f32], explored: &[f32], n: usize, all_cells: bool) -> (f64, f64, usize) {
    let cells = logits.len() / n.max(1);
    let (mut ap, mut chance, mut k) = (0.0, 0.0, 0);
    for i in 0..n {
        let r = i * cells..(i + 1) * cells;
        let keep: Vec<usize> = r.clone().filter(|&j| all_cells || explored[j] == 0.0).collect();
        let labels: Vec<bool> = keep.iter().map(|&j| target[j] > 0.5).collect();
        let pos = labels.iter().filter(|&&l| l).count();
        if pos == 0 {
            continue;
        }
        let scores: Vec<f32> = keep.iter().map(|&j| logits[j]).collect();
        ap += crate::metrics::average_precision(&scores, &labels);
        chance += pos as f64 / labels.len() as f64;
        k += 1;
    }
    (ap, chance, k)
}

/// Validation loss and AP (no augmentation, centre crops, eval mode).
#[allow(clippy::too_many_arguments)]
pub(super) fn evaluate(
    model: &GoalPredictor,
    mut kernel: Option<&mut PatchKernel>,
    ds: &Dataset,
    val: &[SampleRef],
    cfg: &TrainConfig,
    setup: &data::SampleSetup,
    table: &EmbeddingTable,
    names: &[String],
    classes: &[f32],
    device: &Device,
) -> Result<ValScores> {
    use burn::module::Module;
    let m = model.valid();
    let device = device.clone();
    let (vcfg, batches) = validation_batches(cfg, val);
    let (k, c) = (names.len() + 1, cfg.model.crop);
    let table_t = Tensor::<2>::from_data(TensorData::new(classes.to_vec(), [k, cfg.model.embed_dim]), &device);
    let mut total = 0.0;
    let mut n = 0usize;
    let (mut ap, mut chance, mut scored) = (0.0, 0.0, 0usize);
    let (mut right, mut labelled) = (0usize, 0usize);
    let mut by_type = [0usize; crate::model::ROOM_TYPES.len() + 1];
    for refs in &batches {
        let mut b = load_batch(ds, refs, &vcfg, setup, table, names, kernel.is_some())?;
        let explored: Vec<f32> = b.planes.chunks(c * c).skip(1).step_by(2).flatten().copied().collect();
        let target = b.target.clone();
        let (x, y, g) = b.tensors(c, cfg.model.embed_dim, &device);
        let (logits, rooms) = match (kernel.as_deref_mut(), &b.plan) {
            (Some(k), Some(plan)) => {
                let affinity = m.affinity_tokens(x, &b.sparse, g.clone(), table_t.clone());
                crate::model::host::forward_heads(&m, kernel_tokens(k, plan, classes, b.n, &cfg.model, &device), g, affinity)
            }
            _ => m.forward_sparse_heads(x, &b.sparse, g, table_t.clone()),
        };
        if let (Some(r), false) = (rooms, b.rooms.is_empty()) {
            let best: Vec<i64> = r.argmax(1).into_data().convert::<i64>().try_to_vec::<i64>().map_err(|e| Error::Runtime(format!("reading a tensor back: {e:?}")))?;
            let k = cfg.model.up_strides[1];
            let (labels, seen) = (block_centres(&b.rooms, b.n, c, k), block_centres(&explored, b.n, c, k));
            for (i, (&l, &p)) in labels.iter().zip(&best).enumerate() {
                if l > 0 && seen[i] == 0.0 {
                    labelled += 1;
                    by_type[l as usize] += 1;
                    right += (p + 1 == l as i64) as usize;
                }
            }
        }
        let lv: Vec<f32> = logits.clone().into_data().try_to_vec::<f32>().map_err(|e| Error::Runtime(format!("reading a tensor back: {e:?}")))?;
        let (a, ch, k) = batch_ap(&lv, &target, &explored, b.n, cfg.data.target.is_visible());
        (ap, chance, scored) = (ap + a, chance + ch, scored + k);
        let l = bce_with_logits(logits, y, cfg.optim.pos_weight);
        total += l.into_data().try_to_vec::<f32>().map_err(|e| Error::Runtime(format!("reading a tensor back: {e:?}")))?[0] as f64 * b.n as f64;
        n += b.n;
    }
    let mean = |v: f64| (scored > 0).then(|| v / scored as f64);
    let share = |k: usize| (labelled > 0).then(|| k as f64 / labelled as f64);
    let (room_accuracy, room_majority) = (share(right), share(by_type.iter().copied().max().unwrap_or(0)));
    Ok(ValScores { loss: total / n.max(1) as f64, ap: mean(ap), chance_ap: mean(chance), room_accuracy, room_majority })
}

/// The metrics records of the epochs a resumed run already finished (before `start_epoch`); an
/// unreadable file or line is an error, not a silently shorter history.
pub(super) fn finished_epochs_metrics(path: &Path, start_epoch: usize) -> Result<Vec<EpochMetrics>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && start_epoch == 0 => String::new(),
        Err(e) => return Err(Error::io(path, e)),
    };
    let mut metrics = Vec::new();
    for (i, l) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let m: EpochMetrics = serde_json::from_str(l).map_err(|e| Error::format(path, format!("line {}: not a metrics record ({e}); fix or remove the line to resume", i + 1)))?;
        if m.epoch < start_epoch {
            metrics.push(m);
        }
    }
    Ok(metrics)
}

/// Writes `metrics.jsonl` atomically, a JSON line per record.
pub(super) fn write_metrics(path: &Path, metrics: &[EpochMetrics]) -> Result<()> {
    let lines: String = metrics.iter().map(|m| serde_json::to_string(m).expect("serialise") + "\n").collect();
    crate::io::write_atomic(path, lines.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Samples without a target are not scored; explored cells are left out unless all cells
    /// count; chance AP is the share of targets among the cells scored.
    #[test]
    fn batch_ap_scores_the_unexplored_cells_of_samples_with_a_target() {
        // two samples of four cells; sample 0's target is cell 1, ranked second behind an
        // explored cell; sample 1 has no target
        let logits = [0.9, 0.5, 0.1, 0.0, 0.3, 0.2, 0.1, 0.0];
        let target = [0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let explored = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let (ap, chance, scored) = batch_ap(&logits, &target, &explored, 2, false);
        assert_eq!(scored, 1);
        assert!((ap - 1.0).abs() < 1e-12 && (chance - 1.0 / 3.0).abs() < 1e-12, "{ap} {chance}");
        let (ap, chance, scored) = batch_ap(&logits, &target, &explored, 2, true);
        assert_eq!(scored, 1);
        assert!((ap - 0.5).abs() < 1e-12 && (chance - 0.25).abs() < 1e-12, "{ap} {chance}");
    }

    fn record(epoch: usize, step: usize) -> EpochMetrics {
        EpochMetrics::new(epoch, step, &[0.5, 0.25], TargetStats::default(), None, 1e-4, 8.0, 1.0)
    }

    /// `metrics.jsonl` reads back the records of the epochs a resumed run finished; a bad line is
    /// an error naming it, and a missing file is an empty history only for a fresh run.
    #[test]
    fn a_resume_reads_back_the_finished_epochs_records() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("metrics.jsonl");
        write_metrics(&path, &[record(0, 5), record(0, 10), record(1, 20)]).unwrap();
        let back = finished_epochs_metrics(&path, 1).unwrap();
        assert_eq!(back.iter().map(|m| (m.epoch, m.step)).collect::<Vec<_>>(), [(0, 5), (0, 10)]);
        assert!((back[0].train_loss - 0.375).abs() < 1e-12);
        assert_eq!(finished_epochs_metrics(&path, 2).unwrap().len(), 3);
        std::fs::write(&path, "{\"epoch\": 0}\n").unwrap();
        let e = finished_epochs_metrics(&path, 1).unwrap_err().to_string();
        assert!(e.contains("metrics.jsonl") && e.contains("line 1"), "{e}");
        let missing = dir.path().join("none.jsonl");
        assert!(finished_epochs_metrics(&missing, 0).unwrap().is_empty());
        assert!(finished_epochs_metrics(&missing, 1).is_err());
    }
}
