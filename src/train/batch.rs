//! Batches: which samples an epoch trains on and in what order ([`epoch_batches`],
//! [`validation_batches`]), and a batch's samples prepared on worker threads and assembled into
//! the model's input tensors (planes, sparse class weights, targets, goals, room labels).

use burn::tensor::{Device, Tensor, TensorData};
use rand::{SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::TrainConfig;
use super::data::{self, AugmentConfig, prepare};
use crate::embed::EmbeddingTable;
use crate::model::ModelConfig;
use crate::model::patch_kernel::{PatchKernel, PatchPlan};
use crate::store::{Dataset, SampleRef};
use crate::{Error, Result};

/// A batch assembled for a step, `B` samples of a `c × c` crop with `C`-d goal embeddings.
pub(super) struct Batch {
    /// Obstacle and explored planes `[B, 2, c, c]`.
    pub(super) planes: Vec<f32>,
    /// The class weights of every pixel, as sparse entries (`[B, K, c, c]` densified).
    pub(super) sparse: crate::model::SparseClasses,
    /// The kernel's grouping of `planes` + `sparse` (CPU backends), built on the loader thread.
    pub(super) plan: Option<PatchPlan>,
    /// Soft targets `[B, c, c]`.
    pub(super) target: Vec<f32>,
    /// Goal embeddings `[B, C]`.
    pub(super) goal: Vec<f32>,
    /// Room-type labels `[B, c, c]` ([`data::Prepared::rooms`]; 0 where none; empty unless
    /// `model.room_head`).
    pub(super) rooms: Vec<u8>,
    /// Samples in the batch (`B`).
    pub(super) n: usize,
}

impl Batch {
    /// The room-type targets at the room head's grid (every `k`-th pixel of the crop, the
    /// centre of each `k × k` block): one-hot `[B, R, c/k, c/k]` (zero where a pixel has no
    /// label) and the count of labelled pixels; `None` without labels.
    pub(super) fn room_targets(&self, crop: usize, k: usize, device: &Device) -> Option<(Tensor<4>, usize)> {
        let r = crate::model::ROOM_TYPES.len();
        if self.rooms.len() != self.n * crop * crop {
            return None;
        }
        let labels = block_centres(&self.rooms, self.n, crop, k);
        let (side, plane) = (crop / k, (crop / k) * (crop / k));
        let mut onehot = vec![0f32; self.n * r * plane];
        let mut count = 0;
        for (i, &l) in labels.iter().enumerate() {
            if l > 0 {
                let (b, px) = (i / plane, i % plane);
                onehot[(b * r + l as usize - 1) * plane + px] = 1.0;
                count += 1;
            }
        }
        Some((Tensor::<4>::from_data(TensorData::new(onehot, [self.n, r, side, side]), device), count))
    }

    /// Planes `[B, 2, c, c]`, targets `[B, 1, c, c]` and goals `[B, C]` on `device`.
    pub(super) fn tensors(&mut self, crop: usize, embed_dim: usize, device: &Device) -> (Tensor<4>, Tensor<4>, Tensor<2>) {
        let n = self.n;
        (
            Tensor::<4>::from_data(TensorData::new(std::mem::take(&mut self.planes), [n, 2, crop, crop]), device),
            Tensor::<4>::from_data(TensorData::new(std::mem::take(&mut self.target), [n, 1, crop, crop]), device),
            Tensor::<2>::from_data(TensorData::new(std::mem::take(&mut self.goal), [n, embed_dim]), device),
        )
    }
}

/// The samples `refs` (each with its draw seed) prepared in parallel and assembled into a
/// [`Batch`]; `kernel`: also group them for the host patch kernel.
pub(super) fn load_batch(
    ds: &Dataset,
    refs: &[(SampleRef, u64)],
    cfg: &TrainConfig,
    setup: &data::SampleSetup,
    table: &EmbeddingTable,
    names: &[String],
    kernel: bool,
) -> Result<Batch> {
    let prepared: Vec<Result<data::Prepared>> = refs
        .par_iter()
        .map(|&(s, seed)| {
            let maps = ds.read_episode(s.episode)?;
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            Ok(prepare(&maps, s, &cfg.model, &cfg.data, &setup.excluded, setup.cell_rooms(ds, s, &maps).as_ref(), &mut rng))
        })
        .collect();
    let mut b = Batch { planes: Vec::new(), sparse: Default::default(), plan: None, target: Vec::new(), goal: Vec::new(), rooms: Vec::new(), n: 0 };
    let mut labelled = false;
    let (c, patch) = (cfg.model.crop, cfg.model.patch);
    for p in prepared {
        let p = p?;
        b.planes.extend_from_slice(&p.planes);
        for &(px, k, v) in &p.entries {
            b.sparse.push(b.n, px as usize, k as usize, v, c, patch);
        }
        b.target.extend_from_slice(&p.target);
        if cfg.model.room_head {
            // a sample of a scene without a layout: no labels for its pixels
            labelled |= !p.rooms.is_empty();
            b.rooms.extend(if p.rooms.is_empty() { vec![0; c * c] } else { p.rooms });
        }
        let goal = table.get(&names[p.goal as usize])?;
        if cfg.data.goal_noise > 0.0 {
            let mut rng = ChaCha8Rng::seed_from_u64(crate::io::hash_seed(&[b"goal_noise", &refs[b.n].1.to_le_bytes()]));
            b.goal.extend(noisy_goal(goal, cfg.data.goal_noise as f32, &mut rng));
        } else {
            b.goal.extend_from_slice(goal);
        }
        b.n += 1;
    }
    if !labelled {
        b.rooms.clear();
    }
    if kernel {
        b.plan = Some(PatchPlan::new(&b.planes, &b.sparse, b.n, c, patch));
        if cfg.model.affinity_channels == 0 {
            b.sparse = Default::default(); // the plan holds it; the affinity tokens need the entries
        }
    }
    Ok(b)
}

/// `goal + n` rescaled to `|goal|`, `n` Gaussian with `E|n| ≈ sigma·|goal|` ([`DataConfig::goal_noise`](super::DataConfig::goal_noise)).
fn noisy_goal(goal: &[f32], sigma: f32, rng: &mut ChaCha8Rng) -> Vec<f32> {
    use rand::RngExt;
    let norm = goal.iter().map(|v| v * v).sum::<f32>().sqrt();
    let std = sigma * norm / (goal.len() as f32).sqrt();
    // Box–Muller: a standard normal from two uniforms
    let mut normal = || {
        let (u, v): (f32, f32) = (rng.random_range(f32::EPSILON..1.0), rng.random());
        (-2.0 * u.ln()).sqrt() * (std::f32::consts::TAU * v).cos()
    };
    let noisy: Vec<f32> = goal.iter().map(|&v| v + std * normal()).collect();
    let scale = norm / noisy.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    noisy.into_iter().map(|v| v * scale).collect()
}

/// Tokens `[B, n, D]` of a batch through the kernel, as a tensor on `device`.
pub(super) fn kernel_tokens(kernel: &mut PatchKernel, plan: &PatchPlan, classes: &[f32], n: usize, cfg: &ModelConfig, device: &Device) -> Tensor<3> {
    let mut tokens = Vec::new();
    kernel.forward(plan, classes, &mut tokens);
    let g = cfg.grid();
    Tensor::<3>::from_data(TensorData::new(tokens, [n, g * g, cfg.patch_dim]), device)
}

/// The centre pixel of every `k × k` block of `n` planes `[c, c]`: `[n, c/k, c/k]`.
pub(super) fn block_centres<T: Copy>(v: &[T], n: usize, c: usize, k: usize) -> Vec<T> {
    let side = c / k;
    let mut out = Vec::with_capacity(n * side * side);
    for b in 0..n {
        for r in 0..side {
            for col in 0..side {
                out.push(v[b * c * c + (r * k + k / 2) * c + col * k + k / 2]);
            }
        }
    }
    out
}

/// The samples `fit` trains on: the dataset's `train` split (the first
/// `optim.overfit_batches` batches of it when overfitting); an error when there are none.
pub fn training_samples(cfg: &TrainConfig, ds: &Dataset) -> Result<Vec<SampleRef>> {
    let mut train = ds.samples(Some("train"));
    if train.is_empty() {
        return Err(Error::format(ds.root.join("manifest.json"), "no training samples (no train scene has stored input maps)"));
    }
    if let Some(n) = cfg.optim.overfit_batches {
        train.truncate(n.max(1) * cfg.optim.batch_size);
    }
    Ok(train)
}

/// The batches of epoch `epoch` in the order `fit` trains on them, each sample with the seed of
/// its augmentation and goal draw (shuffled per epoch; fixed when overfitting).
pub fn epoch_batches(cfg: &TrainConfig, train: &[SampleRef], epoch: usize) -> Vec<Vec<(SampleRef, u64)>> {
    let mut order: Vec<usize> = (0..train.len()).collect();
    // overfitting a fixed set: the same batches and per-sample draws every epoch
    let overfit = cfg.optim.overfit_batches.is_some();
    let draw_epoch = if overfit { 0 } else { epoch as u64 };
    if !overfit {
        order.shuffle(&mut ChaCha8Rng::seed_from_u64(cfg.optim.seed ^ (epoch as u64 + 1).wrapping_mul(0x9E37_79B9)));
    }
    order.chunks(cfg.optim.batch_size).map(|ch| ch.iter().map(|&i| (train[i], cfg.optim.seed.wrapping_mul(1_000_003) ^ (draw_epoch << 32) ^ i as u64)).collect()).collect()
}

/// The validation batches (`val` split, centre crops, fixed seeds) and the config they are
/// prepared with (augmentation off).
pub fn validation_batches(cfg: &TrainConfig, val: &[SampleRef]) -> (TrainConfig, Vec<Vec<(SampleRef, u64)>>) {
    let mut vcfg = cfg.clone();
    vcfg.data.augment = AugmentConfig { flip: false, rotate: false, random_crop: false };
    // validation scores the task itself: goals shown and exact, whatever training does
    (vcfg.data.hide_goal, vcfg.data.goal_noise) = (0.0, 0.0);
    let batches = val.chunks(cfg.optim.batch_size).map(|chunk| chunk.iter().enumerate().map(|(i, &s)| (s, 7 + i as u64)).collect()).collect();
    (vcfg, batches)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The room labels a batch is scored against are the centres of the head's `k × k` blocks,
    /// one-hot per room type; a sample without labels has none, and a batch without any has no
    /// targets.
    #[test]
    fn room_targets_are_the_block_centres_one_hot() {
        let device = Device::flex();
        let r = crate::model::ROOM_TYPES.len();
        let (crop, k) = (8, 4);
        // two samples; sample 0 labels type 3 (label 4) everywhere, sample 1 nothing
        let labels: Vec<u8> = (0..2 * crop * crop).map(|i| if i < crop * crop { 4 } else { 0 }).collect();
        assert_eq!(block_centres(&labels, 2, crop, k), vec![4, 4, 4, 4, 0, 0, 0, 0]);
        let mut centres: Vec<u32> = (0..crop * crop).map(|i| i as u32).collect();
        centres.extend(centres.clone());
        assert_eq!(block_centres(&centres, 2, crop, k)[..4], [18, 22, 50, 54]);
        let b = Batch { planes: vec![], sparse: Default::default(), plan: None, target: vec![], goal: vec![], rooms: labels, n: 2 };
        let (onehot, count) = b.room_targets(crop, k, &device).unwrap();
        assert_eq!((onehot.dims(), count), ([2, r, 2, 2], 4));
        let hot: Vec<f32> = onehot.into_data().try_to_vec::<f32>().unwrap();
        assert_eq!(hot.iter().sum::<f32>(), 4.0);
        assert!(hot[3 * 4..4 * 4].iter().all(|&v| v == 1.0), "sample 0's pixels are type 3");
        // without labels there are no targets
        let none = Batch { rooms: vec![], ..b };
        assert!(none.room_targets(crop, k, &device).is_none());
    }

    /// A noisy goal keeps its norm and, for relative noise σ, sits at cosine ≈ 1/√(1+σ²) from
    /// the clean one (the noise is nearly orthogonal in 384 dimensions); σ = 0 would be itself.
    #[test]
    fn noisy_goals_keep_their_norm_at_the_expected_angle() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let goal: Vec<f32> = (0..384).map(|i| ((i * 37 % 11) as f32 - 5.0) / 40.0).collect();
        let norm = goal.iter().map(|v| v * v).sum::<f32>().sqrt();
        for sigma in [0.25f32, 0.5, 1.0] {
            let mut cos = 0.0;
            for _ in 0..200 {
                let n = noisy_goal(&goal, sigma, &mut rng);
                let nn = n.iter().map(|v| v * v).sum::<f32>().sqrt();
                assert!((nn - norm).abs() < 1e-4 * norm);
                cos += n.iter().zip(&goal).map(|(a, b)| a * b).sum::<f32>() / (norm * nn) / 200.0;
            }
            let expected = 1.0 / (1.0 + sigma * sigma).sqrt();
            assert!((cos - expected).abs() < 0.02, "σ {sigma}: mean cosine {cos}, expected {expected}");
        }
    }
}
