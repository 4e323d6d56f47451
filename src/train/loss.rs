//! What training minimises and the references it is read against: BCE with logits on the goal's
//! soft targets, the room head's cross-entropy, their sum ([`objective`]), and the base-rate and
//! floor losses of an epoch's targets ([`TargetStats`]).

use burn::tensor::Tensor;
use burn::tensor::activation::log_sigmoid;

/// Binary entropy of a soft target `y`: the least BCE a prediction can reach on it.
fn entropy(y: f64) -> f64 {
    if y <= 0.0 || y >= 1.0 { 0.0 } else { -(y * y.ln() + (1.0 - y) * (1.0 - y).ln()) }
}

/// BCE of the best constant prediction for targets of mean `y`: the entropy of the base rate.
pub fn base_rate_loss(y: f64) -> f64 {
    entropy(y)
}

/// Running sums of an epoch's training targets: their base-rate and floor losses.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct TargetStats {
    sum: f64,
    entropy: f64,
    cells: usize,
}

impl TargetStats {
    pub(super) fn add(&mut self, target: &[f32]) {
        self.sum += target.iter().map(|&v| v as f64).sum::<f64>();
        self.entropy += target.iter().filter(|&&v| v > 0.0 && v < 1.0).map(|&v| entropy(v as f64)).sum::<f64>();
        self.cells += target.len();
    }

    pub(super) fn base_rate_loss(&self) -> f64 {
        base_rate_loss(self.sum / self.cells.max(1) as f64)
    }

    pub(super) fn floor_loss(&self) -> f64 {
        self.entropy / self.cells.max(1) as f64
    }
}

/// Cross-entropy of room-type logits `[B, R, h, w]` against one-hot targets `[B, R, h, w]`
/// (all-zero where a pixel has no label), mean over the `count` labelled pixels.
pub fn room_cross_entropy(logits: Tensor<4>, onehot: Tensor<4>, count: usize) -> Tensor<1> {
    (burn::tensor::activation::log_softmax(logits, 1) * onehot).sum().neg() / count.max(1) as f32
}

/// The step's objective and its reported loss (the goal's BCE): BCE + `weight` × the room
/// head's cross-entropy when the model has a head and the batch labels.
pub(super) fn objective(
    goal: Tensor<4>,
    rooms: Option<Tensor<4>>,
    y: Tensor<4>,
    targets: Option<(Tensor<4>, usize)>,
    pos_weight: Option<f64>,
    weight: f64,
) -> (Tensor<1>, Tensor<1>) {
    let bce = bce_with_logits(goal, y, pos_weight);
    match (rooms, targets) {
        (Some(logits), Some((onehot, count))) if weight > 0.0 && count > 0 => (bce.clone() + room_cross_entropy(logits, onehot, count) * weight as f32, bce),
        _ => (bce.clone(), bce),
    }
}

/// BCE with logits on float targets, mean over cells; optional `pos_weight`.
pub fn bce_with_logits(logits: Tensor<4>, target: Tensor<4>, pos_weight: Option<f64>) -> Tensor<1> {
    let neg_log_sig = log_sigmoid(logits.clone()).neg(); // softplus(−x)
    let l = match pos_weight {
        None => (target.clone().neg() + 1.0) * logits + neg_log_sig,
        Some(p) => (target.clone().neg() + 1.0) * logits + (target * (p - 1.0) + 1.0) * neg_log_sig,
    };
    l.mean()
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    /// The room head's loss: ln R for uniform logits, ~0 for confident right ones, large for
    /// confident wrong ones, and unlabelled pixels count for nothing.
    #[test]
    fn the_room_cross_entropy_scores_labelled_pixels_only() {
        let device = Device::flex();
        let r = crate::model::ROOM_TYPES.len();
        // two samples of 2 × 2 head pixels; sample 0 labels type 3 everywhere, sample 1 nothing
        let onehot: Vec<f32> = (0..2 * r * 4).map(|i| if i < r * 4 && (i / 4) % r == 3 { 1.0 } else { 0.0 }).collect();
        let (onehot, count) = (Tensor::<4>::from_data(TensorData::new(onehot, [2, r, 2, 2]), &device), 4);
        let ce = |logits: Vec<f32>| room_cross_entropy(Tensor::<4>::from_data(TensorData::new(logits, [2, r, 2, 2]), &device), onehot.clone(), count).into_scalar::<f32>();
        assert!((ce(vec![0.0; 2 * r * 4]) - (r as f32).ln()).abs() < 1e-5);
        let confident = |t: usize| (0..2 * r * 4).map(|i| if (i / 4) % r == t { 20.0 } else { 0.0 }).collect::<Vec<f32>>();
        assert!(ce(confident(3)) < 1e-6);
        assert!(ce(confident(5)) > 19.0);
        // sample 1's pixels are unlabelled: whatever its logits, the loss is sample 0's
        let mut wrong_on_unlabelled = confident(3);
        wrong_on_unlabelled[r * 4..].iter_mut().enumerate().for_each(|(i, v)| *v = if (i / 4) % r == 5 { 20.0 } else { 0.0 });
        assert!(ce(wrong_on_unlabelled) < 1e-6);
    }

    /// Soft targets: the floor is their mean entropy, the base rate the entropy of their mean.
    #[test]
    fn target_stats_give_the_floor_and_base_rate_losses() {
        let mut stats = TargetStats::default();
        stats.add(&[0.0, 1.0, 0.5, 0.5]);
        assert!((stats.floor_loss() - 2.0f64.ln() / 2.0).abs() < 1e-12);
        assert!((stats.base_rate_loss() - 2.0f64.ln()).abs() < 1e-12);
        assert_eq!(base_rate_loss(0.0), 0.0);
    }
}
