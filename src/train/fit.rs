//! `fit`'s epoch loop as a small state machine, after `eval::nav`'s `EpisodeRun`: a [`FitRun`]
//! is opened (config checked against the data, run folder locked and prepared, model and
//! optimisers built or resumed), then runs epoch after epoch — `run_epoch` (the optimisation
//! steps, batches decoded on a loader thread a bounded queue ahead) and `end_epoch` (validation,
//! checkpoints, metrics, curves, the resume state) — until the schedule or `--max-steps` ends it.
//! Also the optimiser and its schedule ([`learning_rate`]) and the backends ([`pick_device`]).

use std::path::PathBuf;
use std::sync::mpsc::sync_channel;
use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor, TensorData};
use serde::Serialize;

use super::batch::{Batch, epoch_batches, kernel_tokens, load_batch, training_samples};
use super::config::{OptimConfig, TrainConfig, validate};
use super::curves;
use super::data::SampleSetup;
use super::loss::{TargetStats, objective};
use super::metrics::{EpochMetrics, ValScores, evaluate, finished_epochs_metrics, write_metrics};
use super::resume::{ResumeState, prepare_run_folder, read_resume_state, recorded_config, save_resume_state, trained_scene_ids, write_run_config};
use crate::embed::EmbeddingTable;
use crate::io::{DirLock, StageBar};
use crate::model::patch_kernel::{AdamW, PatchKernel};
use crate::model::{GoalPredictor, ModelConfig, checkpoint};
use crate::store::{Dataset, SampleRef};
use crate::vocab::Vocabulary;
use crate::{Error, Result};

/// `fit` options from the command line.
#[derive(Debug, Clone)]
pub struct FitJob {
    pub config: TrainConfig,
    pub out: PathBuf,
    pub max_steps: Option<usize>,
    /// A progress bar over the steps (loss, learning rate, samples/s, ETA) on stderr, with a
    /// line per validation and per epoch.
    pub progress: bool,
    /// Continue from `out/resume/` (model, optimizer, schedule and data order of the last
    /// completed epoch); the result equals an uninterrupted run.
    pub resume: bool,
    /// Remove the run already in `out` ([`RUN_FILES`](super::RUN_FILES)) before training. Without it (and
    /// without `resume`), an `out` that holds a run is refused: its old `epoch-*` checkpoints
    /// would otherwise sit beside the new run's and be scored as this run's.
    pub overwrite: bool,
    /// Backend: `flex` (default, burn's pure-Rust CPU backend), `ndarray` (burn-ndarray), or
    /// `wgpu` (GPU; needs the `wgpu` cargo feature).
    pub device: String,
}

/// The burn device for a backend name (without autodiff).
pub fn pick_device(name: &str) -> Result<Device> {
    match name {
        "flex" | "cpu" => Ok(Device::flex()),
        #[allow(deprecated)]
        "ndarray" => Ok(Device::ndarray()),
        #[cfg(feature = "wgpu")]
        "wgpu" | "gpu" => Ok(Device::wgpu(Default::default())),
        #[cfg(not(feature = "wgpu"))]
        "wgpu" | "gpu" => Err(Error::Config("this build has no GPU backend; rebuild with `cargo build --release --features wgpu`".into())),
        other => Err(Error::Config(format!("unknown device {other:?}; use flex, ndarray or wgpu"))),
    }
}

/// What a run did.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FitReport {
    pub steps: usize,
    pub samples: usize,
    pub seconds: f64,
    pub first_loss: f64,
    pub last_loss: f64,
    pub best_val_loss: Option<f64>,
    /// The loss of the best constant prediction (the base rate ȳ of the last epoch's targets:
    /// `−ȳ ln ȳ − (1 − ȳ) ln(1 − ȳ)`). A loss near it means nothing beyond the rate was learnt.
    pub base_rate_loss: f64,
    /// The lowest loss any prediction reaches on the last epoch's targets: their mean entropy
    /// (targets are soft confidences, so it is not 0). Learning is the gap below the base rate.
    pub floor_loss: f64,
}

/// Cosine decay with linear warm-up.
pub fn learning_rate(o: &OptimConfig, step: usize, total: usize) -> f64 {
    if step < o.warmup_steps {
        return o.lr * (step + 1) as f64 / o.warmup_steps as f64;
    }
    let t = (step - o.warmup_steps) as f64 / (total.saturating_sub(o.warmup_steps)).max(1) as f64;
    o.min_lr + 0.5 * (o.lr - o.min_lr) * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos())
}

/// AdamW with the run's weight decay and optional gradient-norm clipping (paper Sec. 4.2).
fn adamw(o: &OptimConfig) -> ModuleOptimizer {
    let mut a = AdamWConfig::new().with_weight_decay(o.weight_decay as f32).with_epsilon(1e-8);
    if let Some(clip) = o.grad_clip {
        a = a.with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(clip as f32)));
    }
    a.init()
}

/// Whether a backend trains the patch embedding with the host kernel (CPU backends: the
/// kernel is several times faster than burn's generic path there; GPUs keep burn's).
fn uses_patch_kernel(device: &str) -> bool {
    matches!(device, "flex" | "cpu" | "ndarray")
}

/// The host patch kernel, starting from the model's patch-embedding weight.
fn patch_kernel_of(model: &GoalPredictor, cfg: &ModelConfig) -> PatchKernel {
    PatchKernel::new(model.patch_weight_host(), cfg.embed_dim + 2, cfg.patch * cfg.patch, cfg.patch_dim)
}

/// Trains; writes `out/{epoch-NNN,last,best}.safetensors`, `out/config.json`, `out/metrics.jsonl`,
/// and the learning curves `out/train_loss.csv` and `out/curves.png` ([`curves`]). With
/// `job.progress`, a progress bar over the run's steps (loss, learning rate, samples/s, ETA) on
/// stderr, with a line above it per validation and per epoch.
pub fn fit(job: &FitJob, vocab: &Vocabulary) -> Result<FitReport> {
    let mut run = FitRun::open(job, vocab)?;
    while !run.finished() {
        let tally = run.run_epoch()?;
        run.end_epoch(tally)?;
    }
    Ok(run.close())
}

/// What a run reads and never changes: its job, the data, the class embeddings, the devices and
/// the schedule.
struct RunInputs<'j> {
    job: &'j FitJob,
    cfg: &'j TrainConfig,
    ds: Dataset,
    table: EmbeddingTable,
    setup: SampleSetup,
    /// The dataset's category names (a sample's goal indexes them).
    names: Vec<String>,
    /// Class embeddings `[K, C]` on the host (for the patch kernel) and as a tensor on the
    /// autodiff device (for burn).
    classes: Vec<f32>,
    class_tensor: Tensor<2>,
    /// `[data.features]`'s per-batch class features, when on.
    features: Option<BatchFeatures>,
    train: Vec<SampleRef>,
    val: Vec<SampleRef>,
    /// The backend without autodiff (validation) and with it (training).
    base_device: Device,
    device: Device,
    /// Whether the host patch kernel trains the patch embedding ([`uses_patch_kernel`]).
    use_kernel: bool,
    kernel_opt: AdamW,
    steps_per_epoch: usize,
    /// Steps of the whole schedule (every configured epoch; `--max-steps` only stops early).
    total: usize,
    /// The step the run stops at.
    stop: usize,
    /// `out/resume` and the config a resume state there must have been written with.
    resume_dir: PathBuf,
    cfg_json: serde_json::Value,
}

impl RunInputs<'_> {
    /// Whether the run validates at all (it has a `val` split and is not overfitting).
    fn validates(&self) -> bool {
        !self.val.is_empty() && self.cfg.optim.overfit_batches.is_none()
    }

    /// Whether the run validates after `step` within an epoch (`optim.eval_every`); an epoch's
    /// last step is validated by `end_epoch` instead.
    fn validates_mid_epoch(&self, step: usize) -> bool {
        let end_of_epoch = step % self.steps_per_epoch == 0 || step == self.stop;
        self.cfg.optim.eval_every.is_some_and(|e| e > 0 && step % e == 0) && !end_of_epoch && self.validates()
    }
}

/// What the steps change: the model and its optimisers.
struct Learner {
    /// The model (`None` only while a step holds it, or after a step failed).
    model: Option<GoalPredictor>,
    optim: ModuleOptimizer,
    /// The host patch-embedding kernel (CPU backends), which trains the patch weight on its own:
    /// the model takes the kernel's weight at every epoch's end.
    kernel: Option<PatchKernel>,
}

impl Learner {
    fn model(&self) -> &GoalPredictor {
        self.model.as_ref().expect("the model is in its slot between steps")
    }

    /// One optimisation step on batch `b` at `step` (the schedule's learning rate, dropout
    /// seeded by the step): the step's BCE, or an error when it is not finite.
    fn step(&mut self, inputs: &RunInputs, b: &mut Batch, step: usize) -> Result<f64> {
        let cfg = inputs.cfg;
        // Reproducible dropout: burn's dropout layers draw from the backend's one
        // process-wide RNG, so the step holds it from seeding to the last draw.
        let _rng = (cfg.model.dropout > 0.0).then(|| crate::model::BACKEND_RNG.lock().unwrap_or_else(|p| p.into_inner()));
        inputs.device.seed(cfg.optim.seed ^ (step as u64).wrapping_mul(0x2545_F491_4F6C_DD1D));
        let (x, y, g) = b.tensors(cfg.model.crop, cfg.model.embed_dim, &inputs.device);
        let current = self.model.take().expect("the model is in its slot between steps");
        let lr = learning_rate(&cfg.optim, step, inputs.total);
        let (lv, grads) = loss_and_grads(inputs, &current, b, (x, y, g), self.kernel.as_mut(), step, lr)?;
        if !lv.is_finite() {
            return Err(Error::Runtime(format!(
                "loss became {lv} at step {step}; stopping. The last good checkpoint is {} (lower optim.lr or set optim.grad_clip)",
                inputs.job.out.join("last.safetensors").display()
            )));
        }
        self.model = Some(self.optim.step(lr, current, grads));
        Ok(lv)
    }

    /// The model's scores on the validation split ([`evaluate`]).
    fn validate(&mut self, inputs: &RunInputs) -> Result<ValScores> {
        let model = self.model.as_ref().expect("the model is in its slot between steps");
        evaluate(model, self.kernel.as_mut(), &inputs.ds, &inputs.val, inputs.cfg, &inputs.setup, &inputs.table, &inputs.names, &inputs.classes, &inputs.base_device)
    }

    /// Gives the model the patch weight the host kernel trained.
    fn take_kernel_weight(&mut self) {
        if let Some(k) = &self.kernel {
            let model = self.model.take().expect("the model is in its slot between steps");
            self.model = Some(model.with_patch_weight(k.weight.clone()));
        }
    }
}

/// What an epoch's steps gave, for `end_epoch`.
struct EpochTally {
    epoch: usize,
    started: Instant,
    /// The BCE of every step.
    losses: Vec<f64>,
    samples: usize,
    targets: TargetStats,
    /// The records of the validations within the epoch (`optim.eval_every`).
    mid: Vec<EpochMetrics>,
}

impl EpochTally {
    fn new(epoch: usize) -> Self {
        EpochTally { epoch, started: Instant::now(), losses: Vec::new(), samples: 0, targets: TargetStats::default(), mid: Vec::new() }
    }

    /// Mean training loss of the epoch so far.
    fn mean_loss(&self) -> f64 {
        self.losses.iter().sum::<f64>() / self.losses.len().max(1) as f64
    }

    fn samples_per_s(&self) -> f64 {
        self.samples as f64 / self.started.elapsed().as_secs_f64()
    }

    /// The `metrics.jsonl` record after `step` (`run_started`: when the run was opened).
    fn record(&self, step: usize, val: Option<ValScores>, lr: f64, run_started: Instant) -> EpochMetrics {
        EpochMetrics::new(self.epoch, step, &self.losses, self.targets, val, lr, self.samples_per_s(), run_started.elapsed().as_secs_f64())
    }
}

/// A training run in progress: what it reads, the model and optimisers, where it is in the
/// schedule and what it recorded so far.
struct FitRun<'j> {
    inputs: RunInputs<'j>,
    learner: Learner,
    /// The next epoch to run.
    epoch: usize,
    /// Steps taken (by this run and, resumed, the run before it).
    step: usize,
    /// The best epoch score so far (validation loss, or the epoch's training loss without
    /// validation): `best.safetensors`'s.
    best: f64,
    /// Set once the run reached its last step.
    stopped: bool,
    report: FitReport,
    /// The records of `metrics.jsonl` and the `(step, loss)` pairs of `train_loss.csv`.
    metrics: Vec<EpochMetrics>,
    step_losses: Vec<(usize, f64)>,
    started: Instant,
    bar: StageBar,
    /// The run folder's lock, held until the run is closed.
    _lock: DirLock,
}

impl<'j> FitRun<'j> {
    /// Opens a run: loads the data and checks the config against it, locks and prepares the run
    /// folder (refusing or clearing a run already there), builds the model and its optimisers —
    /// from the resume state with `job.resume` — and writes `config.json`.
    fn open(job: &'j FitJob, vocab: &Vocabulary) -> Result<Self> {
        let cfg = &job.config;
        let ds = Dataset::open(&cfg.data.dir)?;
        ds.require_vocabulary(vocab)?;
        let table = EmbeddingTable::load(&cfg.data.table)?;
        let setup = validate(cfg, &ds, &table, vocab)?;
        let names = ds.manifest.vocab.categories.clone();
        let train = training_samples(cfg, &ds)?;
        let val: Vec<SampleRef> = ds.samples(Some("val"));
        std::fs::create_dir_all(&job.out).map_err(|e| Error::io(&job.out, e))?;
        let lock = DirLock::acquire(&job.out)?;
        crate::io::remove_stale_temporaries(&job.out);
        let recorded = recorded_config(cfg)?;
        prepare_run_folder(&job.out, job.resume, job.overwrite, &serde_json::to_value(&recorded).expect("configs serialise"))?;
        let classes: Vec<f32> = crate::embed::langmap::class_table(&table, &names, &ds.manifest.vocab.other)?;
        let base_device = pick_device(&job.device)?;
        let use_kernel = uses_patch_kernel(&job.device);
        let device = base_device.clone().autodiff();
        let mut model: GoalPredictor = cfg.model.init_seeded(cfg.optim.seed, &device);
        let resume_dir = job.out.join("resume");
        let cfg_json = serde_json::to_value(cfg).expect("configs serialise");
        let state = if job.resume { read_resume_state(&resume_dir, &cfg_json)? } else { None };
        if let Some(st) = &state {
            model = st.load_model(&resume_dir, &cfg.model, &device)?;
        }
        let mut optim = adamw(&cfg.optim);
        let mut kernel = use_kernel.then(|| patch_kernel_of(&model, &cfg.model));
        let kernel_opt = AdamW::new(cfg.optim.weight_decay as f32, 1e-8, cfg.optim.grad_clip.map(|c| c as f32));
        if let Some(st) = &state {
            optim = st.load_optimizer(&resume_dir, optim)?;
            if let Some(k) = kernel.as_mut() {
                st.load_kernel(&resume_dir, k)?;
            }
        }
        let class_tensor = Tensor::<2>::from_data(TensorData::new(classes.clone(), [names.len() + 1, cfg.model.embed_dim]), &device);
        let features = cfg.data.features.is_on().then(|| BatchFeatures::new(&cfg.data.features, &table, &names, &classes, vocab, cfg.optim.seed)).transpose()?;
        write_run_config(&job.out, cfg, &recorded, &ds, &table, &trained_scene_ids(&ds, &train))?;
        let steps_per_epoch = train.len().div_ceil(cfg.optim.batch_size);
        let total = steps_per_epoch * cfg.optim.epochs;
        let stop = job.max_steps.unwrap_or(usize::MAX).min(total);
        let mut report = FitReport::default();
        let (mut epoch, mut step, mut best, mut metrics) = (0, 0, f64::INFINITY, Vec::new());
        if let Some(st) = &state {
            (epoch, step, best) = (st.epochs_done, st.step, st.best);
            (report.first_loss, report.samples) = (st.first_loss, st.samples);
            metrics = finished_epochs_metrics(&job.out.join("metrics.jsonl"), epoch)?;
        }
        let step_losses = curves::read_step_losses(&job.out.join(curves::STEP_LOSSES), step)?;
        let bar = StageBar::new(job.progress, "fit", stop.saturating_sub(step) as u64, "steps");
        let inputs = RunInputs {
            job,
            cfg,
            ds,
            table,
            setup,
            names,
            classes,
            class_tensor,
            features,
            train,
            val,
            base_device,
            device,
            use_kernel,
            kernel_opt,
            steps_per_epoch,
            total,
            stop,
            resume_dir,
            cfg_json,
        };
        let learner = Learner { model: Some(model), optim, kernel };
        Ok(FitRun { inputs, learner, epoch, step, best, stopped: false, report, metrics, step_losses, started: Instant::now(), bar, _lock: lock })
    }

    /// Whether the run is over: every epoch ran, or its last step was taken.
    fn finished(&self) -> bool {
        self.stopped || self.epoch >= self.inputs.cfg.optim.epochs
    }

    /// Runs the steps of the next epoch (up to the run's last step). Its batches are decoded and
    /// augmented on a loader thread, a bounded queue ahead of the steps; a panic there is an
    /// error, raised before anything of the epoch is written.
    fn run_epoch(&mut self) -> Result<EpochTally> {
        let FitRun { inputs, learner, epoch, step, report, bar, started, .. } = self;
        let (epoch, cfg) = (*epoch, inputs.cfg);
        let mut tally = EpochTally::new(epoch);
        let batches = epoch_batches(cfg, &inputs.train, epoch);
        let (tx, rx) = sync_channel::<Result<Batch>>(2);
        std::thread::scope(|scope| -> Result<()> {
            let (batches, ds, setup, table, names, use_kernel) = (&batches, &inputs.ds, &inputs.setup, &inputs.table, &inputs.names, inputs.use_kernel);
            // `tx` moves into the producer, so the queue closes when the epoch's batches are sent.
            let producer = scope.spawn(move || {
                for (i, b) in batches.iter().enumerate() {
                    loader_fault_point(epoch, i);
                    if tx.send(load_batch(ds, b, cfg, setup, table, names, use_kernel)).is_err() {
                        break;
                    }
                }
            });
            for batch in rx.iter() {
                if *step >= inputs.stop {
                    break;
                }
                let mut b = batch?;
                tally.targets.add(&b.target);
                let lv = learner.step(inputs, &mut b, *step)?;
                if *step == 0 {
                    report.first_loss = lv;
                }
                report.last_loss = lv;
                tally.losses.push(lv);
                tally.samples += b.n;
                *step += 1;
                let lr = learning_rate(&cfg.optim, *step, inputs.total);
                bar.inc(1, || format!("epoch {epoch} loss {lv:.5} lr {lr:.2e} {:.2} samples/s", tally.samples_per_s()));
                if inputs.validates_mid_epoch(*step) {
                    let v = learner.validate(inputs)?;
                    tally.mid.push(tally.record(*step, Some(v), lr, *started));
                    if inputs.job.progress {
                        bar.println(&format!("fit: step {step} {}", v.summary()));
                    }
                }
            }
            drop(rx);
            // A loader panic closes the queue early: the epoch would look finished. Fail instead,
            // before this epoch's checkpoints and metrics are written.
            producer.join().map_err(|panic| {
                let why = panic.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| panic.downcast_ref::<String>().cloned()).unwrap_or_else(|| "unknown panic".into());
                Error::Runtime(format!("the data loader thread panicked in epoch {epoch} ({why}); no checkpoint was written for this epoch — report it with the dataset and config"))
            })?;
            Ok(())
        })?;
        Ok(tally)
    }

    /// Ends the epoch `tally` ran: the model takes the kernel's patch weight, is validated and
    /// saved (`epoch-NNN`, `last`, and `best` when it scores best), the epoch's records join
    /// `metrics.jsonl` and the curves, and an epoch run to its end leaves a resume state.
    fn end_epoch(&mut self, mut tally: EpochTally) -> Result<()> {
        let (inputs, epoch, step) = (&self.inputs, tally.epoch, self.step);
        let out = &inputs.job.out;
        self.learner.take_kernel_weight();
        self.report.samples += tally.samples;
        self.metrics.append(&mut tally.mid);
        self.report.base_rate_loss = tally.targets.base_rate_loss();
        self.report.floor_loss = tally.targets.floor_loss();
        let val_scores = if inputs.validates() { Some(self.learner.validate(inputs)?) } else { None };
        let val_loss = val_scores.map(|v| v.loss);
        let model = self.learner.model();
        checkpoint::save(model, &out.join(format!("epoch-{epoch:03}.safetensors")))?;
        checkpoint::save(model, &out.join("last.safetensors"))?;
        let score = val_loss.unwrap_or_else(|| tally.mean_loss());
        if score < self.best {
            self.best = score;
            checkpoint::save(model, &out.join("best.safetensors"))?;
        }
        let record = tally.record(step, val_scores, learning_rate(&inputs.cfg.optim, step, inputs.total), self.started);
        if inputs.job.progress {
            let val = val_scores.map_or(String::new(), |v| format!(", {}", v.summary()));
            self.bar.println(&format!(
                "fit: epoch {epoch} ended at step {step}/{}: train loss {:.5} (base rate {:.5}){val}",
                inputs.total,
                record.train_loss,
                tally.targets.base_rate_loss()
            ));
        }
        self.metrics.push(record);
        write_metrics(&out.join("metrics.jsonl"), &self.metrics)?;
        self.step_losses.extend(tally.losses.iter().enumerate().map(|(i, &l)| (step - tally.losses.len() + i + 1, l)));
        curves::write_step_losses(&out.join(curves::STEP_LOSSES), &self.step_losses)?;
        curves::plot(&out.join(curves::CURVES), &self.step_losses, &self.metrics)?;
        self.report.best_val_loss = val_loss.map(|v| self.report.best_val_loss.map_or(v, |b: f64| b.min(v)));
        if step % inputs.steps_per_epoch == 0 && step > 0 {
            let counters = ResumeState {
                epochs_done: epoch + 1,
                step,
                best: self.best,
                first_loss: self.report.first_loss,
                samples: self.report.samples,
                param_ids: Vec::new(),
                config: inputs.cfg_json.clone(),
                patch_kernel_time: self.learner.kernel.as_ref().map(|k| k.time),
                dir: format!("epoch-{epoch:03}"),
            };
            save_resume_state(&inputs.resume_dir, counters, self.learner.model(), &self.learner.optim, self.learner.kernel.as_ref())?;
        }
        self.stopped = step >= inputs.stop;
        self.epoch += 1;
        Ok(())
    }

    /// Closes the run (its bar cleared, its folder unlocked): what it did.
    fn close(self) -> FitReport {
        self.bar.finish();
        FitReport { steps: self.step, seconds: self.started.elapsed().as_secs_f64(), ..self.report }
    }
}

/// One step's BCE loss and the model's gradients for batch `b` (`tensors`: planes, targets,
/// goals). On CPU the patch embedding and attention run as host kernels and the patch kernel
/// takes its own AdamW step here (when the loss is finite); on GPU burn runs throughout.
fn loss_and_grads(
    inputs: &RunInputs,
    model: &GoalPredictor,
    b: &Batch,
    tensors: (Tensor<4>, Tensor<4>, Tensor<2>),
    kernel: Option<&mut PatchKernel>,
    step: usize,
    lr: f64,
) -> Result<(f64, GradientsParams)> {
    let (x, y, g) = tensors;
    let (cfg, pos_weight) = (inputs.cfg, inputs.cfg.optim.pos_weight);
    Ok(match (kernel, &b.plan) {
        (Some(k), Some(plan)) => {
            let drawn = inputs.features.as_ref().map(|f| f.draw(step, &inputs.device));
            let (classes, class_tensor) = drawn.as_ref().map_or((&inputs.classes, &inputs.class_tensor), |(c, t)| (c, t));
            let tokens = kernel_tokens(k, plan, classes, b.n, &cfg.model, &inputs.device);
            let affinity = model.affinity_tokens(x, &b.sparse, g.clone(), class_tensor.clone());
            let rooms = b.room_targets(cfg.model.crop, cfg.model.up_strides[1], &inputs.device);
            let out =
                crate::model::host::forward_backward(model, tokens, g, affinity, |l, r| objective(l, r, y, rooms, pos_weight, cfg.optim.room_loss), cfg.optim.seed ^ step as u64);
            if out.loss.is_finite() {
                k.backward(plan, &out.dtokens);
                k.step(lr, &inputs.kernel_opt);
            }
            (out.loss, out.grads)
        }
        _ => {
            let class_tensor = match &inputs.features {
                Some(f) => f.draw(step, &inputs.device).1,
                None => inputs.class_tensor.clone(),
            };
            let (l, r) = model.forward_sparse_heads(x, &b.sparse, g, class_tensor);
            let (loss, reported) = objective(l, r, y, b.room_targets(cfg.model.crop, cfg.model.up_strides[1], &inputs.device), pos_weight, cfg.optim.room_loss);
            let lv = reported.into_data().try_to_vec::<f32>().map_err(|e| Error::Runtime(format!("reading a tensor back: {e:?}")))?[0] as f64;
            (lv, GradientsParams::from_grads(loss.backward(), model))
        }
    })
}

/// `[data.features]`: each batch's class features (categories, then `other`, which stays
/// clean): per category a raw name's embedding drawn by its HM3DSem count (with `raw_names`),
/// turned to `cosine` with itself in a random direction (below 1). A pure function of the seed
/// and the step, so a resumed run draws what the uninterrupted one did.
struct BatchFeatures {
    /// Per category: its candidate features and their weights (its name alone without
    /// `raw_names`).
    candidates: Vec<Vec<(Vec<f32>, u64)>>,
    other: Vec<f32>,
    cosine: f32,
    seed: u64,
}

impl BatchFeatures {
    fn new(cfg: &super::config::FeatureMapsConfig, table: &EmbeddingTable, names: &[String], classes: &[f32], vocab: &Vocabulary, seed: u64) -> Result<Self> {
        let dim = table.dim;
        let raw = if cfg.raw_names {
            let shipped = EmbeddingTable::from_bytes(crate::embed::features::PROCEDURAL_RAW_NAMES).map_err(|e| Error::Runtime(format!("the shipped raw-name table is broken: {e}")))?;
            if shipped.encoder != table.encoder || shipped.weights_sha256 != table.weights_sha256 || shipped.dim != dim {
                return Err(Error::Config(format!(
                    "data.features.raw_names needs raw-name embeddings of the training table's encoder ({}), and the shipped raw-name table is of {}: leave raw_names out",
                    table.encoder, shipped.encoder
                )));
            }
            Some(shipped)
        } else {
            None
        };
        let mut candidates = Vec::with_capacity(names.len());
        for (k, name) in names.iter().enumerate() {
            let own = classes[k * dim..(k + 1) * dim].to_vec();
            let mut c: Vec<(Vec<f32>, u64)> = Vec::new();
            if let (Some(raw), Some((_, cat))) = (&raw, vocab.find(name)) {
                for (r, count) in &cat.raw_names {
                    if let Ok(v) = raw.get(r) {
                        c.push((v.to_vec(), (*count).max(1)));
                    }
                }
            }
            if c.is_empty() {
                c.push((own, 1));
            }
            candidates.push(c);
        }
        let other = classes[names.len() * dim..].to_vec();
        Ok(BatchFeatures { candidates, other, cosine: cfg.cosine as f32, seed })
    }

    /// Step `step`'s class table `[K, C]`, on the host and on `device`.
    fn draw(&self, step: usize, device: &Device) -> (Vec<f32>, Tensor<2>) {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(crate::io::hash_seed(&[b"ovexp batch features", &self.seed.to_le_bytes(), &(step as u64).to_le_bytes()]));
        let mut out = Vec::with_capacity((self.candidates.len() + 1) * self.other.len());
        for c in &self.candidates {
            let total: u64 = c.iter().map(|x| x.1).sum();
            let mut x = rng.random_range(0..total);
            let f = c.iter().find(|(_, w)| if x < *w { true } else { x -= w; false }).map_or(&c[0].0, |p| &p.0);
            if self.cosine < 1.0 {
                out.extend(crate::embed::features::noisy_feature(f, self.cosine, &mut rng));
            } else {
                out.extend_from_slice(f);
            }
        }
        out.extend_from_slice(&self.other);
        let k = self.candidates.len() + 1;
        let t = Tensor::<2>::from_data(TensorData::new(out.clone(), [k, self.other.len()]), device);
        (out, t)
    }
}

/// Fault injection for the tests, like [`crate::io`]'s: `OVEXP_FAULT_LOADER_PANIC=E:B` makes the
/// loader thread panic before batch B of epoch E, as a bug in decoding would.
fn loader_fault_point(epoch: usize, batch: usize) {
    if let Some(v) = LOADER_FAULT.get_or_init(|| std::env::var("OVEXP_FAULT_LOADER_PANIC").ok()) {
        if v.split_once(':').and_then(|(e, b)| Some((e.parse::<usize>().ok()?, b.parse::<usize>().ok()?))) == Some((epoch, batch)) {
            panic!("injected loader fault (OVEXP_FAULT_LOADER_PANIC={v})");
        }
    }
}

static LOADER_FAULT: std::sync::OnceLock<Option<String>> = std::sync::OnceLock::new();

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn batch_features_draw_raw_names_by_count_turned_to_the_cosine_and_the_same_at_the_same_step() {
        let vocab = Vocabulary::embedded();
        let table = EmbeddingTable::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors")).unwrap();
        let names: Vec<String> = ["sofa", "chair"].iter().map(|s| s.to_string()).collect();
        let classes = crate::embed::langmap::class_table(&table, &names, "other").unwrap();
        let raw = EmbeddingTable::from_bytes(crate::embed::features::PROCEDURAL_RAW_NAMES).unwrap();
        let dim = table.dim;
        let cos = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f32>();
        let device = Device::flex();
        let cfg = super::super::config::FeatureMapsConfig { raw_names: true, cosine: 1.0 };
        let f = BatchFeatures::new(&cfg, &table, &names, &classes, vocab, 0).unwrap();
        let sofa = &vocab.find("sofa").unwrap().1.raw_names;
        let mut seen = std::collections::BTreeMap::<String, usize>::new();
        for step in 0..400 {
            let (t, tensor) = f.draw(step, &device);
            assert_eq!(tensor.dims(), [3, dim]);
            assert_eq!(&t[2 * dim..], &classes[2 * dim..], "`other` stays clean");
            let row = &t[..dim];
            let name = sofa.iter().find(|(r, _)| raw.get(r).is_ok_and(|v| v == row)).map(|r| r.0.clone()).expect("a raw name of sofa");
            *seen.entry(name).or_default() += 1;
            if step < 3 {
                assert_eq!(f.draw(step, &device).0, t, "a pure function of the step");
            }
        }
        // drawn by HM3DSem instance counts: the most frequent raw name most often
        let top = sofa.iter().filter(|r| raw.contains(&r.0)).max_by_key(|r| r.1).unwrap().0.clone();
        assert_eq!(seen.iter().max_by_key(|e| e.1).unwrap().0, &top, "{seen:?}");
        assert!(seen.len() > 1, "{seen:?}");
        let noisy = BatchFeatures::new(&super::super::config::FeatureMapsConfig { raw_names: false, cosine: 0.3 }, &table, &names, &classes, vocab, 0).unwrap();
        let (t, _) = noisy.draw(5, &device);
        for k in 0..2 {
            let c = cos(&t[k * dim..(k + 1) * dim], &classes[k * dim..(k + 1) * dim]);
            assert!((c - 0.3).abs() < 1e-4, "category {k}: cosine {c}");
        }
        assert_ne!(noisy.draw(6, &device).0, t, "a new direction every batch");
    }

    /// Linear warm-up to `lr` over `warmup_steps`, then a cosine from `lr` to `min_lr` at the
    /// schedule's end, flat after it.
    #[test]
    fn the_learning_rate_warms_up_then_decays_on_a_cosine() {
        let o = OptimConfig { lr: 1e-3, min_lr: 1e-5, warmup_steps: 10, ..OptimConfig::default() };
        let total = 110;
        assert!((learning_rate(&o, 0, total) - 1e-4).abs() < 1e-15);
        assert!((learning_rate(&o, 9, total) - 1e-3).abs() < 1e-15);
        assert!((learning_rate(&o, 10, total) - 1e-3).abs() < 1e-15);
        assert!((learning_rate(&o, 60, total) - (1e-3 + 1e-5) / 2.0).abs() < 1e-12);
        assert!((learning_rate(&o, total, total) - 1e-5).abs() < 1e-15);
        assert!((learning_rate(&o, total + 50, total) - 1e-5).abs() < 1e-15);
        let rates: Vec<f64> = (10..=total).map(|s| learning_rate(&o, s, total)).collect();
        assert!(rates.windows(2).all(|w| w[1] <= w[0]));
    }

    /// Only the CPU backends train the patch embedding with the host kernel.
    #[test]
    fn the_cpu_backends_use_the_patch_kernel() {
        assert!(uses_patch_kernel("flex") && uses_patch_kernel("cpu") && uses_patch_kernel("ndarray"));
        assert!(!uses_patch_kernel("wgpu") && !uses_patch_kernel("gpu"));
        assert!(pick_device("tpu").unwrap_err().to_string().contains("flex, ndarray or wgpu"));
    }
}
