//! `ovexp-train fit`: text-only training of the goal predictor on language maps built on the fly
//! from the factory's categorical maps (folded fast path), with BCE, AdamW and a cosine schedule
//! (paper Sec. 3.4, 4.2).
//!
//! The parts, in the order a run uses them:
//! - `config`: the TOML config (`[data]`, `[model]`, `[optim]`) and its checks against the data;
//! - [`data`]: one sample prepared from a stored episode (crop, augmentation, goal, target);
//! - `batch`: the epoch's batches and a batch assembled into the model's tensors;
//! - `loss`: BCE, the room head's cross-entropy and the targets' reference losses;
//! - `fit`: [`fit()`] and its epoch loop, a small state machine (open, run an epoch, end it);
//! - `metrics`: validation (loss, AP against chance, room accuracy) and `metrics.jsonl`;
//! - `resume`: the run folder, its `config.json` and the resume state of every epoch;
//! - [`curves`]: `train_loss.csv` and `curves.png`;
//! - [`export`]: the same batches written out for other frameworks.

mod batch;
mod config;
pub mod curves;
pub mod data;
pub mod export;
mod fit;
mod loss;
mod metrics;
mod resume;

pub use batch::{epoch_batches, training_samples, validation_batches};
pub use config::{DataConfig, OptimConfig, TrainConfig, validate};
pub use fit::{FitJob, FitReport, fit, learning_rate, pick_device};
pub use loss::{base_rate_loss, bce_with_logits, room_cross_entropy};
pub use resume::{RUN_FILES, run_entries, trained_scene_ids};
