//! Confidence intervals for evaluation metrics: percentile bootstrap of a mean, of a paired
//! difference (two policies on the same episodes) and of a ratio of means (AP over chance AP,
//! SPL over FBE's SPL). Seeded, so a table reproduces exactly.
//!
//! Observations are not independent: episodes cluster by scene (4–8 per house) and offline
//! cases by episode within a scene. Every interval therefore resamples the clustering
//! ([`Design`]): the scenes with replacement, then within each drawn scene its episodes with
//! replacement, then (offline) within each drawn episode its cases — the two-stage (here up to
//! three-stage) bootstrap of Davison & Hinkley (1997, Sec. 3.8). Resampling every stage is on the
//! conservative side; resampling the observations as if independent is not, and gave intervals
//! too narrow when a few houses decide a mean. [`Design::iid`] is that old design, kept for
//! comparison.

use std::collections::BTreeMap;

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

/// A ratio of means with its interval, or why it has none.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct Ratio {
    /// `None` when the ratio is undefined: the denominator's mean is 0 (e.g. FBE's SPL when FBE
    /// succeeded in no episode).
    pub interval: Option<Interval>,
    /// Why `interval` is `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub undefined: Option<String>,
    /// Resamples whose denominator was 0: left out of the interval (which then covers the
    /// others only), counted here so that a reader sees how many.
    #[serde(default)]
    pub zero_denominator_resamples: usize,
    #[serde(default)]
    pub resamples: usize,
}

impl Ratio {
    /// `1.14 [1.09, 1.19]` with `digits` decimals, `–` when undefined, and how many resamples
    /// had a zero denominator when any had.
    pub fn show(&self, digits: usize) -> String {
        match self.interval {
            None => "–".into(),
            Some(v) => {
                let s = format!("{:.d$} [{:.d$}, {:.d$}]", v.mean, v.lo, v.hi, d = digits);
                if self.zero_denominator_resamples > 0 { format!("{s} ({} of {} resamples ÷0)", self.zero_denominator_resamples, self.resamples) } else { s }
            }
        }
    }
}

/// How observations cluster, outermost first: each observation's path of cluster keys
/// (`[scene]` for closed-loop episodes, `[scene, episode]` for offline cases). A resample draws
/// the top-level clusters with replacement, then within every drawn cluster its sub-clusters
/// with replacement, and so on down to the observations.
#[derive(Debug, Clone)]
pub struct Design {
    root: Node,
    len: usize,
}

#[derive(Debug, Clone)]
enum Node {
    Leaf(usize),
    Inner(Vec<Node>),
}

/// What `eval.json` records of the resampling unit.
pub const EPISODE_UNIT: &str = "scenes, then episodes within each scene (two-stage cluster bootstrap)";
/// What `eval.json` records of the resampling unit of offline cases.
pub const CASE_UNIT: &str = "scenes, then episodes within each scene, then cases within each episode (three-stage cluster bootstrap)";

impl Design {
    /// Independent observations (no clustering): the plain bootstrap.
    pub fn iid(n: usize) -> Self {
        Design { root: Node::Inner((0..n).map(Node::Leaf).collect()), len: n }
    }

    /// Clusters from each observation's key path (every path of the same length), in
    /// first-seen order so a resample does not depend on how keys sort.
    pub fn nested<K: Ord + Clone>(paths: &[Vec<K>]) -> Self {
        fn build<K: Ord + Clone>(items: Vec<(usize, &[K])>) -> Node {
            if items.iter().all(|(_, p)| p.is_empty()) {
                return Node::Inner(items.into_iter().map(|(i, _)| Node::Leaf(i)).collect());
            }
            let mut order: Vec<K> = Vec::new();
            let mut groups: BTreeMap<K, Vec<(usize, &[K])>> = BTreeMap::new();
            for (i, p) in items {
                let (k, rest) = p.split_first().expect("key paths of one design have the same length");
                if !groups.contains_key(k) {
                    order.push(k.clone());
                }
                groups.entry(k.clone()).or_default().push((i, rest));
            }
            Node::Inner(order.into_iter().map(|k| build(groups.remove(&k).expect("grouped"))).collect())
        }
        let items: Vec<(usize, &[K])> = paths.iter().enumerate().map(|(i, p)| (i, p.as_slice())).collect();
        Design { root: build(items), len: paths.len() }
    }

    /// Observations in the design.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The top-level clusters (scenes).
    pub fn clusters(&self) -> usize {
        match &self.root {
            Node::Inner(c) => c.len(),
            Node::Leaf(_) => 1,
        }
    }

    /// One resample: observation indices, drawn stage by stage.
    fn draw(&self, rng: &mut ChaCha8Rng, out: &mut Vec<usize>) {
        fn go(node: &Node, rng: &mut ChaCha8Rng, out: &mut Vec<usize>) {
            match node {
                Node::Leaf(i) => out.push(*i),
                Node::Inner(children) => {
                    for _ in 0..children.len() {
                        go(&children[rng.random_range(0..children.len())], rng, out);
                    }
                }
            }
        }
        out.clear();
        go(&self.root, rng, out);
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

/// Mean of `values` with its bootstrap interval under `design`. Empty input gives a zero
/// interval; a single value a degenerate one.
///
/// # Panics
/// When `design` does not describe `values.len()` observations (a caller bug).
pub fn mean_interval(values: &[f64], design: &Design, seed: u64) -> Interval {
    assert_eq!(values.len(), design.len(), "the design must describe every value");
    let point = mean(values);
    if values.len() < 2 {
        return Interval { mean: point, lo: point, hi: point };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB007_57A9);
    let mut idx = Vec::with_capacity(values.len());
    let mut stats = Vec::with_capacity(RESAMPLES);
    for _ in 0..RESAMPLES {
        design.draw(&mut rng, &mut idx);
        stats.push(idx.iter().map(|&i| values[i]).sum::<f64>() / idx.len().max(1) as f64);
    }
    percentile(point, &mut stats)
}

/// Mean of `a[i] − b[i]` (the same cases scored by two methods) with its bootstrap interval
/// under `design` (pairs are resampled together).
///
/// # Panics
/// When the slices differ in length (a caller bug: pairs must be matched first).
pub fn paired_difference(a: &[f64], b: &[f64], design: &Design, seed: u64) -> Interval {
    assert_eq!(a.len(), b.len(), "paired samples must be matched");
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    mean_interval(&d, design, seed)
}

/// `mean(num) / mean(den)` with its bootstrap interval under `design`, resampling the pairs
/// `(num[i], den[i])` together (AP over chance AP per case, SPL over FBE's per episode).
/// Undefined (no interval, the reason given) when `mean(den)` is 0; resamples whose
/// denominator is 0 are left out of the interval and counted.
pub fn ratio_interval(num: &[f64], den: &[f64], design: &Design, seed: u64) -> Ratio {
    assert_eq!(num.len(), den.len(), "ratio samples must be matched");
    assert_eq!(num.len(), design.len(), "the design must describe every pair");
    let n = num.len();
    if n == 0 {
        return Ratio { undefined: Some("no observations".into()), ..Ratio::default() };
    }
    if mean(den) == 0.0 {
        return Ratio { undefined: Some(format!("the denominator's mean is 0 over all {n} observations")), ..Ratio::default() };
    }
    let point = mean(num) / mean(den);
    if n < 2 {
        return Ratio { interval: Some(Interval { mean: point, lo: point, hi: point }), ..Ratio::default() };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xB007_57A9);
    let mut idx = Vec::with_capacity(n);
    let mut stats = Vec::with_capacity(RESAMPLES);
    let mut zero = 0;
    for _ in 0..RESAMPLES {
        design.draw(&mut rng, &mut idx);
        let (s, t) = idx.iter().fold((0.0, 0.0), |(s, t), &i| (s + num[i], t + den[i]));
        if t != 0.0 {
            stats.push(s / t);
        } else {
            zero += 1;
        }
    }
    if stats.is_empty() {
        return Ratio {
            undefined: Some(format!("every one of {RESAMPLES} resamples had a zero denominator")),
            zero_denominator_resamples: zero,
            resamples: RESAMPLES,
            ..Ratio::default()
        };
    }
    Ratio { interval: Some(percentile(point, &mut stats)), undefined: None, zero_denominator_resamples: zero, resamples: RESAMPLES }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_of_a_known_distribution_covers_its_true_mean_about_95_percent_of_the_time() {
        // Bernoulli(0.3) samples of 200: the interval should cover 0.3 in ~95 % of 200 trials.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut covered = 0;
        let design = Design::iid(200);
        for trial in 0..200u64 {
            let v: Vec<f64> = (0..200).map(|_| (rng.random::<f64>() < 0.3) as u8 as f64).collect();
            let ci = mean_interval(&v, &design, trial);
            assert!(ci.lo <= ci.mean && ci.mean <= ci.hi, "{ci:?}");
            covered += (ci.lo <= 0.3 && 0.3 <= ci.hi) as usize;
        }
        assert!((180..=198).contains(&covered), "covered {covered}/200");
        // and its width shrinks like 1/sqrt(n): ±1.96·sqrt(0.21/200) ≈ ±0.064
        let v: Vec<f64> = (0..200).map(|i| (i % 10 < 3) as u8 as f64).collect();
        let ci = mean_interval(&v, &design, 1);
        assert!((ci.hi - ci.lo - 0.127).abs() < 0.02, "{ci:?}");
    }

    /// Episodes of one house share the house: with a house effect much larger than the
    /// per-episode noise, the plain bootstrap's intervals are far too narrow (they cover the
    /// true mean about a third of the time here), the clustered ones are not.
    #[test]
    fn clustered_intervals_cover_the_mean_of_clustered_data_and_iid_ones_do_not() {
        let (houses, per_house, trials) = (12, 15, 120usize);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let paths: Vec<Vec<usize>> = (0..houses * per_house).map(|i| vec![i / per_house]).collect();
        let (clustered, iid) = (Design::nested(&paths), Design::iid(houses * per_house));
        assert_eq!((clustered.clusters(), clustered.len()), (houses, houses * per_house));
        let normal = |rng: &mut ChaCha8Rng| (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
        let (mut cover_clustered, mut cover_iid) = (0, 0);
        for t in 0..trials {
            let effect: Vec<f64> = (0..houses).map(|_| normal(&mut rng)).collect();
            let v: Vec<f64> = (0..houses * per_house).map(|i| effect[i / per_house] + 0.3 * normal(&mut rng)).collect();
            let (a, b) = (mean_interval(&v, &clustered, t as u64), mean_interval(&v, &iid, t as u64));
            assert!(a.hi - a.lo > 2.0 * (b.hi - b.lo), "clustered {a:?} iid {b:?}");
            cover_clustered += (a.lo <= 0.0 && 0.0 <= a.hi) as usize;
            cover_iid += (b.lo <= 0.0 && 0.0 <= b.hi) as usize;
        }
        assert!(cover_clustered * 100 >= trials * 85, "clustered covered {cover_clustered}/{trials}");
        assert!(cover_iid * 100 <= trials * 60, "iid covered {cover_iid}/{trials}");
    }

    /// A three-level design (scene → episode → case) draws every level: a resample holds as
    /// many observations as a scene's episodes hold cases, and only cases of drawn episodes.
    #[test]
    fn a_nested_design_resamples_within_the_clusters_it_drew() {
        let paths = vec![vec!["a", "1"], vec!["a", "1"], vec!["a", "2"], vec!["b", "3"], vec!["b", "3"], vec!["b", "3"]];
        let d = Design::nested(&paths);
        assert_eq!(d.clusters(), 2);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut idx = Vec::new();
        for _ in 0..200 {
            d.draw(&mut rng, &mut idx);
            // two scenes drawn; scene a contributes 2 episodes of 1–2 cases, scene b 1 episode of 3
            assert!((4..=12).contains(&idx.len()), "{idx:?}");
            assert!(idx.iter().all(|&i| i < paths.len()));
        }
        // a constant has a zero-width interval whatever the design
        let ci = mean_interval(&[0.5; 6], &d, 1);
        assert_eq!((ci.lo, ci.hi), (0.5, 0.5));
    }

    #[test]
    fn identical_policies_have_a_zero_paired_difference_and_a_shifted_one_is_detected() {
        let a: Vec<f64> = (0..100).map(|i| (i as f64 * 0.37).sin().abs()).collect();
        let design = Design::nested(&(0..100).map(|i| vec![i / 5]).collect::<Vec<_>>());
        let d = paired_difference(&a, &a, &design, 3);
        assert_eq!((d.mean, d.lo, d.hi), (0.0, 0.0, 0.0));
        let b: Vec<f64> = a.iter().map(|x| x + 0.05).collect();
        let d = paired_difference(&b, &a, &design, 3);
        assert!((d.mean - 0.05).abs() < 1e-12 && d.lo > 0.0, "{d:?}");
        // noisy pairs around the same mean: the interval straddles 0
        let c: Vec<f64> = a.iter().enumerate().map(|(i, x)| x + if i % 2 == 0 { 0.1 } else { -0.1 }).collect();
        let d = paired_difference(&c, &a, &design, 3);
        assert!(d.lo < 0.0 && d.hi > 0.0, "{d:?}");
    }

    #[test]
    fn ratio_interval_is_the_ratio_of_means_and_an_undefined_ratio_says_why() {
        let num = [2.0, 4.0, 6.0, 8.0];
        let den = [1.0, 2.0, 3.0, 4.0];
        let r = ratio_interval(&num, &den, &Design::iid(4), 0);
        let v = r.interval.unwrap();
        assert!((v.mean - 2.0).abs() < 1e-12 && (v.lo - 2.0).abs() < 1e-12 && (v.hi - 2.0).abs() < 1e-12);
        assert_eq!(r.zero_denominator_resamples, 0);
        assert_eq!(mean_interval(&[], &Design::iid(0), 0), Interval::default());
        assert_eq!(mean_interval(&[0.5], &Design::iid(1), 0), Interval { mean: 0.5, lo: 0.5, hi: 0.5 });
        // FBE's SPL 0 in every episode: no ratio, printed as "–", with the reason
        let u = ratio_interval(&[1.0, 1.0], &[0.0, 0.0], &Design::iid(2), 0);
        assert_eq!(u.interval, None);
        assert!(u.undefined.as_deref().unwrap().contains("denominator"), "{u:?}");
        assert_eq!(u.show(2), "–");
        // one non-zero denominator in ten: about (9/10)^10 ≈ 35 % of resamples divide by 0 —
        // left out of the interval and counted
        let num = [1.0; 10];
        let mut den = [0.0; 10];
        den[3] = 0.5;
        let r = ratio_interval(&num, &den, &Design::iid(10), 5);
        assert!(r.interval.is_some());
        assert!((500..900).contains(&r.zero_denominator_resamples), "{r:?}");
        assert!(r.show(2).contains("resamples ÷0"), "{}", r.show(2));
    }
}
