//! Metrics shared by training and evaluation: average precision of a ranking, and the seeded
//! (cluster) bootstrap intervals every reported figure carries ([`stats`]).
//!
//! It sits below both [`crate::train`] (validation AP each epoch) and [`crate::eval`] (offline
//! AP, closed-loop Success and SPL), so neither imports the other.

pub mod stats;

/// Average precision of `scores` for binary `labels` (ties broken by order; 0 without positives).
pub fn average_precision(scores: &[f32], labels: &[bool]) -> f64 {
    let mut idx: Vec<usize> = (0..scores.len()).collect();
    idx.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]));
    let positives = labels.iter().filter(|&&l| l).count();
    if positives == 0 {
        return 0.0;
    }
    let (mut tp, mut ap) = (0usize, 0.0);
    for (rank, &i) in idx.iter().enumerate() {
        if labels[i] {
            tp += 1;
            ap += tp as f64 / (rank + 1) as f64;
        }
    }
    ap / positives as f64
}

#[cfg(test)]
mod tests {
    use super::average_precision;

    #[test]
    fn average_precision_is_one_for_a_perfect_ranking_and_the_rate_for_a_constant_one() {
        let labels = [true, false, true, false, false];
        assert!((average_precision(&[0.9, 0.1, 0.8, 0.2, 0.3], &labels) - 1.0).abs() < 1e-12);
        // worst ranking: positives last (ranks 4 and 5) → (1/4 + 2/5) / 2
        assert!((average_precision(&[0.1, 0.9, 0.2, 0.8, 0.7], &labels) - (0.25 + 0.4) / 2.0).abs() < 1e-12);
        assert_eq!(average_precision(&[0.5; 3], &[false; 3]), 0.0);
    }
}
