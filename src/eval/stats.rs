//! Confidence intervals for evaluation metrics: percentile bootstrap of a mean over cases or
//! episodes, of a paired difference (two policies on the same episodes), and of a ratio of means
//! (AP over chance AP). Seeded, so a table reproduces exactly.

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 2000;
/// Two-sided coverage of every interval.
pub const LEVEL: f64 = 0.95;

/// A point estimate with its 95 % confidence interval.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct Interval {
    pub mean: f64,
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    /// `0.353 [0.301, 0.402]`.
    pub fn show(&self) -> String {
        format!("{:.3} [{:.3}, {:.3}]", self.mean, self.lo, self.hi)
    }

    /// Whether the whole interval lies above `v`.
    pub fn above(&self, v: f64) -> bool {
        self.lo > v
    }
}

/// The `LEVEL` percentile interval of `stats` (sorted in place) around `mean`.
fn percentile(mean: f64, stats: &mut [f64]) -> Interval {
    if stats.is_empty() {
        return Interval { mean, lo: mean, hi: mean };
    }
    stats.sort_by(f64::total_cmp);
    let q = |p: f64| stats[((p * (stats.len() - 1) as f64).round() as usize).min(stats.len() - 1)];
    let a = (1.0 - LEVEL) / 2.0;
    Interval { mean, lo: q(a), hi: q(1.0 - a) }
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() { 0.0 } else { v.iter().sum::<f64>() / v.len() as f64 }
}

/// Mean of `values` with its bootstrap interval (resampling the values with replacement).
/// Empty input gives a zero interval; a single value a degenerate one.
pub fn mean_interval(values: &[f64], seed: u64) -> Interval {
    ratio_interval(values, &vec![1.0; values.len()], seed)
}

/// Mean of `a[i] − b[i]` (the same cases scored by two methods) with its bootstrap interval.
///
/// # Panics
/// When the slices differ in length (a caller bug: pairs must be matched first).
pub fn paired_difference(a: &[f64], b: &[f64], seed: u64) -> Interval {
    assert_eq!(a.len(), b.len(), "paired samples must be matched");
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    mean_interval(&d, seed)
}

/// `mean(num) / mean(den)` with its bootstrap interval, resampling the pairs `(num[i], den[i])`
/// together (e.g. AP over chance AP per case). A resample whose denominator is 0 is skipped.
pub fn ratio_interval(num: &[f64], den: &[f64], seed: u64) -> Interval {
    assert_eq!(num.len(), den.len(), "ratio samples must be matched");
    let n = num.len();
    let point = if mean(den) != 0.0 { mean(num) / mean(den) } else { 0.0 };
    if n < 2 {
        return Interval { mean: point, lo: point, hi: point };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB007_57A9);
    let mut stats = Vec::with_capacity(RESAMPLES);
    for _ in 0..RESAMPLES {
        let (mut s, mut t) = (0.0, 0.0);
        for _ in 0..n {
            let i = rng.random_range(0..n);
            s += num[i];
            t += den[i];
        }
        if t != 0.0 {
            stats.push(s / t);
        }
    }
    percentile(point, &mut stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_of_a_known_distribution_covers_its_true_mean_about_95_percent_of_the_time() {
        // Bernoulli(0.3) samples of 200: the interval should cover 0.3 in ~95 % of 200 trials.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut covered = 0;
        for trial in 0..200u64 {
            let v: Vec<f64> = (0..200).map(|_| (rng.random::<f64>() < 0.3) as u8 as f64).collect();
            let ci = mean_interval(&v, trial);
            assert!(ci.lo <= ci.mean && ci.mean <= ci.hi, "{ci:?}");
            covered += (ci.lo <= 0.3 && 0.3 <= ci.hi) as usize;
        }
        assert!((180..=198).contains(&covered), "covered {covered}/200");
        // and its width shrinks like 1/sqrt(n): ±1.96·sqrt(0.21/200) ≈ ±0.064
        let v: Vec<f64> = (0..200).map(|i| (i % 10 < 3) as u8 as f64).collect();
        let ci = mean_interval(&v, 1);
        assert!((ci.hi - ci.lo - 0.127).abs() < 0.02, "{ci:?}");
    }

    #[test]
    fn identical_policies_have_a_zero_paired_difference_and_a_shifted_one_is_detected() {
        let a: Vec<f64> = (0..100).map(|i| (i as f64 * 0.37).sin().abs()).collect();
        let d = paired_difference(&a, &a, 3);
        assert_eq!((d.mean, d.lo, d.hi), (0.0, 0.0, 0.0));
        let b: Vec<f64> = a.iter().map(|x| x + 0.05).collect();
        let d = paired_difference(&b, &a, 3);
        assert!((d.mean - 0.05).abs() < 1e-12 && d.lo > 0.0, "{d:?}");
        // noisy pairs around the same mean: the interval straddles 0
        let c: Vec<f64> = a.iter().enumerate().map(|(i, x)| x + if i % 2 == 0 { 0.1 } else { -0.1 }).collect();
        let d = paired_difference(&c, &a, 3);
        assert!(d.lo < 0.0 && d.hi > 0.0, "{d:?}");
    }

    #[test]
    fn ratio_interval_is_the_ratio_of_means_and_degenerate_inputs_do_not_panic() {
        let num = [2.0, 4.0, 6.0, 8.0];
        let den = [1.0, 2.0, 3.0, 4.0];
        let r = ratio_interval(&num, &den, 0);
        assert!((r.mean - 2.0).abs() < 1e-12 && (r.lo - 2.0).abs() < 1e-12 && (r.hi - 2.0).abs() < 1e-12);
        assert_eq!(mean_interval(&[], 0), Interval::default());
        assert_eq!(mean_interval(&[0.5], 0), Interval { mean: 0.5, lo: 0.5, hi: 0.5 });
        assert_eq!(ratio_interval(&[1.0, 1.0], &[0.0, 0.0], 0).mean, 0.0);
    }
}
