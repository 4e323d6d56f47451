//! The non-learned semantic baseline: a co-occurrence prior that spreads the probability of the
//! goal from the categories already on the map into the space around them, using the per-room
//! statistics the procedural houses are drawn from (`datasets/vocab/room_object_stats.tsv`,
//! HM3DSem v0.2 regions). It answers whether the maps hold a signal that beats frontier
//! exploration without any training, and is the bar a learned predictor must clear.
//!
//! For goal `g` and map category `k`, the affinity is the chance that a room holding `k` also
//! holds `g`, with room types equally likely a priori:
//! `A(g, k) = Σ_r p(k|r)·p(g|r) / Σ_r p(k|r)` (`A(g, g) = 1`: a partly seen goal continues into
//! unexplored space). On the 20 cm planning grid the evidence `S(c) = max_k A(g, k)·M_k(c)` is
//! spread by a max-product Gaussian of σ = [`PriorConfig::sigma`] (each cell takes the strongest
//! nearby evidence, discounted by distance: `max_e S(e)·exp(−d²/2σ²)`), and the probability is
//! `floor + (1 − floor)·spread`: where nothing related is near, the prior is flat and Eq. 6 falls
//! back to the nearest frontier (FBE). (A summed blur saturated near any furnished area, so the
//! prior was flat where it mattered: measured, it chose FBE's goal in 500 of 500 seen cases.)

use std::collections::{BTreeMap, HashMap};

use serde::{Deserialize, Serialize};

use crate::mapping::CategoricalMap;
use crate::vocab::{Label, Vocabulary};
use crate::{Error, Result};

/// Spread and floor of the prior.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PriorConfig {
    /// Gaussian σ of the spread (m): about half a room.
    pub sigma: f32,
    /// Probability where no related category is near.
    pub floor: f32,
}

impl Default for PriorConfig {
    fn default() -> Self {
        PriorConfig { sigma: 1.5, floor: 0.05 }
    }
}

/// Co-occurrence prior for the categories of one dataset's maps.
pub struct CooccurrencePrior {
    pub config: PriorConfig,
    /// Map category names (the dataset's vocabulary order).
    categories: Vec<String>,
    /// Room type → label → presence probability.
    rooms: BTreeMap<String, HashMap<Label, f32>>,
    vocab: Vocabulary,
}

impl CooccurrencePrior {
    /// The prior from the embedded room statistics for maps whose channels are `categories`.
    pub fn from_room_stats(vocab: &Vocabulary, categories: &[String], config: PriorConfig) -> Self {
        let mut rooms: BTreeMap<String, HashMap<Label, f32>> = BTreeMap::new();
        for (room, stats) in crate::synth::room_stats() {
            let entry = rooms.entry(room.clone()).or_default();
            for s in stats {
                let label = vocab.classify(&s.category);
                if matches!(label, Label::Category(_) | Label::Unseen(_)) {
                    // several raw names of one label: present if any is (independence)
                    let p = entry.entry(label).or_insert(0.0);
                    *p = 1.0 - (1.0 - *p) * (1.0 - s.p_present);
                }
            }
        }
        CooccurrencePrior { config, categories: categories.to_vec(), rooms, vocab: vocab.clone() }
    }

    /// The prior's goal input for goal `name`: `A(goal, k)` for every map category `k` (plays
    /// the role a goal embedding plays for a checkpoint). A goal the room statistics never
    /// list gets only its own channel (the prior is then FBE until the goal is in view).
    pub fn goal_weights(&self, name: &str) -> Result<Vec<f32>> {
        let goal = self.goal_label(name)?;
        let mut w = vec![0f32; self.categories.len()];
        for (k, cat) in self.categories.iter().enumerate() {
            let Some((label, _)) = self.vocab.find(cat) else {
                continue;
            };
            if label == goal {
                w[k] = 1.0;
                continue;
            }
            let (mut num, mut den) = (0.0f32, 0.0f32);
            for probs in self.rooms.values() {
                let pk = probs.get(&label).copied().unwrap_or(0.0);
                num += pk * probs.get(&goal).copied().unwrap_or(0.0);
                den += pk;
            }
            if den > 0.0 {
                w[k] = num / den;
            }
        }
        Ok(w)
    }

    fn goal_label(&self, name: &str) -> Result<Label> {
        match self.vocab.find(name) {
            Some((l @ (Label::Category(_) | Label::Unseen(_)), _)) => Ok(l),
            _ => Err(Error::Config(format!("goal {name:?} is not a category of vocabulary {}", self.vocab.name()))),
        }
    }

    /// `p(goal | room type)`: the chance that a room of type `room` holds the goal (0 for a
    /// room type the statistics do not list).
    pub fn presence(&self, room: &str, goal: &str) -> Result<f32> {
        let goal = self.goal_label(goal)?;
        Ok(self.rooms.get(room).and_then(|p| p.get(&goal)).copied().unwrap_or(0.0))
    }

    /// The mean of [`Self::presence`] over the room types (room types equally likely).
    pub fn mean_presence(&self, goal: &str) -> Result<f32> {
        let goal = self.goal_label(goal)?;
        Ok(self.rooms.values().map(|p| p.get(&goal).copied().unwrap_or(0.0)).sum::<f32>() / self.rooms.len().max(1) as f32)
    }

    /// Goal probabilities over the whole map (`M × M`, row-major) for goal weights `weights`
    /// ([`Self::goal_weights`]), computed on cells of `coarse` map cells per side.
    pub fn probabilities(&self, map: &CategoricalMap, weights: &[f32], coarse: usize) -> Vec<f32> {
        let m = map.frame.size;
        let side = m.div_ceil(coarse);
        let mut evidence = vec![0f32; side * side];
        for (&(cell, k), &v) in &map.semantic {
            let w = weights.get(k as usize).copied().unwrap_or(0.0);
            if w > 0.0 {
                let (r, c) = (cell as usize / m, cell as usize % m);
                let e = &mut evidence[(r / coarse) * side + c / coarse];
                *e = e.max(w * v as f32 / 255.0);
            }
        }
        let sigma = (self.config.sigma / (map.frame.cell * coarse as f32)).max(1e-3);
        let spread = gaussian_max_filter(&evidence, side, sigma);
        let floor = self.config.floor;
        let mut out = vec![0f32; m * m];
        for (i, p) in out.iter_mut().enumerate() {
            let (r, c) = (i / m / coarse, (i % m) / coarse);
            *p = floor + (1.0 - floor) * spread[r * side + c];
        }
        out
    }
}

/// Max-product filter with a Gaussian of peak 1: `out(c) = max_e v(e)·exp(−|c − e|² / 2σ²)`,
/// truncated at 3σ. Separable (the Gaussian factorises and max distributes over the product),
/// and unlike a summed blur it does not saturate where many cells of one object lie together.
fn gaussian_max_filter(v: &[f32], side: usize, sigma: f32) -> Vec<f32> {
    let r = (3.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-r..=r).map(|d| (-(d * d) as f32 / (2.0 * sigma * sigma)).exp()).collect();
    let pass = |src: &[f32], horizontal: bool| {
        let mut dst = vec![0f32; src.len()];
        for z in 0..side {
            for x in 0..side {
                let s = src[z * side + x];
                if s == 0.0 {
                    continue;
                }
                for (j, &k) in kernel.iter().enumerate() {
                    let d = j as isize - r;
                    let (nx, nz) = if horizontal { (x as isize + d, z as isize) } else { (x as isize, z as isize + d) };
                    if nx >= 0 && nz >= 0 && (nx as usize) < side && (nz as usize) < side {
                        let t = &mut dst[nz as usize * side + nx as usize];
                        *t = t.max(s * k);
                    }
                }
            }
        }
        dst
    };
    pass(&pass(v, true), false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::MapFrame;

    fn prior() -> CooccurrencePrior {
        let v = Vocabulary::embedded();
        let cats: Vec<String> = v.categories().iter().map(|c| c.name.clone()).collect();
        CooccurrencePrior::from_room_stats(v, &cats, PriorConfig::default())
    }

    #[test]
    fn affinities_follow_the_room_statistics() {
        let p = prior();
        let v = Vocabulary::embedded();
        let idx = |n: &str| v.category_index(n).unwrap() as usize;
        let toilet = p.goal_weights("toilet").unwrap();
        assert_eq!(toilet[idx("toilet")], 1.0);
        // a bathroom fixture says more about the toilet than a bedroom one does
        assert!(toilet[idx("towel")] > 3.0 * toilet[idx("bed")], "towel {} bed {}", toilet[idx("towel")], toilet[idx("bed")]);
        let bed = p.goal_weights("bed").unwrap();
        assert!(bed[idx("pillow")] > bed[idx("sink")]);
        // unseen goals get affinities too (their names are in the statistics)
        let micro = p.goal_weights("microwave").unwrap();
        assert!(micro.iter().any(|&w| w > 0.0));
        assert!(p.goal_weights("no such thing").is_err());
    }

    #[test]
    fn probability_peaks_next_to_related_evidence_and_is_flat_without_it() {
        let p = prior();
        let v = Vocabulary::embedded();
        let m = 200;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.05 };
        let mut map = CategoricalMap::new(frame, v.categories().len());
        let w = p.goal_weights("toilet").unwrap();
        let flat = p.probabilities(&map, &w, 4);
        assert!(flat.iter().all(|&x| (x - 0.05).abs() < 1e-6));
        let towel = v.category_index("towel").unwrap();
        map.semantic.insert((100 * m as u32 + 100, towel), 255);
        let prob = p.probabilities(&map, &w, 4);
        let at = |r: usize, c: usize| prob[r * m + c];
        assert!(at(100, 100) > at(100, 130) && at(100, 130) > at(100, 190), "{} {} {}", at(100, 100), at(100, 130), at(100, 190));
        assert!(at(100, 190) < 0.06);
    }

    /// A room built so that the toilet always sits just beyond the frontier next to a towel (and
    /// a bed elsewhere on the frontier has nothing behind it): Eq. 6 on the prior finds it far
    /// more often than on a flat prediction (FBE) or a random unexplored cell.
    #[test]
    fn the_prior_beats_fbe_and_random_when_the_goal_sits_next_to_its_cue() {
        use crate::eval::policy::{GoalInput, GoalPolicy, long_term_goal};
        use crate::plan::PlanGrid;
        use rand::{RngExt, SeedableRng};
        let p = prior();
        let v = Vocabulary::embedded();
        let (towel, bed) = (v.category_index("towel").unwrap(), v.category_index("bed").unwrap());
        let w = p.goal_weights("toilet").unwrap();
        let m = 240;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.05 };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut hits = [0usize; 3]; // prior, fbe, random
        let trials = 40;
        for _ in 0..trials {
            let mut map = CategoricalMap::new(frame, v.categories().len());
            let c = m as f32 / 2.0;
            for r in 0..m {
                for col in 0..m {
                    if ((r as f32 - c).powi(2) + (col as f32 - c).powi(2)).sqrt() < 60.0 {
                        map.explored[r * m + col] = 255;
                    }
                }
            }
            let at = |angle: f32, radius: f32| {
                let (r, col) = ((c + radius * angle.sin()).round() as usize, (c + radius * angle.cos()).round() as usize);
                r * m + col
            };
            let cue = rng.random_range(0.0..std::f32::consts::TAU);
            let decoy = cue + std::f32::consts::PI;
            for d in -2i32..=2 {
                let a = d as f32 * 0.02;
                map.semantic.insert((at(cue + a, 55.0) as u32, towel), 255);
                map.semantic.insert((at(decoy + a, 55.0) as u32, bed), 255);
            }
            let toilet = at(cue, 68.0);
            let mut grid = PlanGrid::new(&map, []);
            let agent = grid.of((m / 2) * m + m / 2, m);
            grid.free(agent);
            for (i, policy) in [GoalPolicy::Prior(&p), GoalPolicy::Frontier, GoalPolicy::Random].iter().enumerate() {
                let goal = if i == 0 { GoalInput::CategoryWeights(w.clone()) } else { GoalInput::None };
                let (g, _) = long_term_goal(policy, &map, &grid, agent, &goal, crate::plan::LAMBDA, &mut rng).unwrap();
                let g = grid.center(g.expect("a frontier is reachable"), m);
                let d2 = ((g / m) as f32 - (toilet / m) as f32).powi(2) + ((g % m) as f32 - (toilet % m) as f32).powi(2);
                hits[i] += (d2.sqrt() <= 20.0) as usize;
            }
        }
        eprintln!("hits of {trials}: prior {} fbe {} random {}", hits[0], hits[1], hits[2]);
        assert!(hits[0] >= trials * 9 / 10, "{hits:?}");
        assert!(hits[0] > 3 * hits[1].max(hits[2]).max(1), "{hits:?}");
    }

    /// A prediction holding NaN is an error naming the policy, not a goal: `f32::max` in the
    /// coarse map would drop the NaN silently, and a NaN first candidate used to win for good.
    #[test]
    fn a_nan_prediction_is_an_error_naming_the_policy() {
        use crate::eval::policy::{GoalInput, GoalPolicy, long_term_goal};
        use crate::plan::PlanGrid;
        use rand::SeedableRng;
        let mut p = prior();
        p.config.floor = f32::NAN; // every cell's probability becomes NaN
        let m = 96;
        let mut map = CategoricalMap::new(MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.05 }, Vocabulary::embedded().categories().len());
        for r in 40..56 {
            map.explored[r * m + 40..r * m + 56].fill(255);
        }
        let mut grid = PlanGrid::new(&map, []);
        let agent = grid.of(48 * m + 48, m);
        grid.free(agent);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let goal = GoalInput::CategoryWeights(p.goal_weights("toilet").unwrap());
        let err = long_term_goal(&GoalPolicy::Prior(&p), &map, &grid, agent, &goal, crate::plan::LAMBDA, &mut rng).unwrap_err().to_string();
        assert!(err.contains("cooccurrence") && err.contains("NaN"), "{err}");
        // the same map without the NaN gives a goal
        p.config.floor = 0.01;
        assert!(long_term_goal(&GoalPolicy::Prior(&p), &map, &grid, agent, &goal, crate::plan::LAMBDA, &mut rng).unwrap().0.is_some());
    }
}
