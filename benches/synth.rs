//! Realism of the procedural houses against real homes (issue 17's measurement): the number of
//! rooms of each type per house against HM3DSem's (`datasets/vocab/hm3dsem_room_counts.tsv`,
//! derived from its per-scene region votes by `scripts/derive_room_counts.py`) as a total-variation
//! distance per type, and two furniture-group statistics: the fraction of chairs within 1 m of a
//! table and of nightstands within 0.5 m of a bed (horizontal gap between their boxes).
//! One JSON line per figure. Run: `cargo bench --bench synth [-- --quick]`; `OVEXP_SYNTH_SEED`
//! picks the houses' seed (default 7, as the factory's coverage bench).

use std::collections::BTreeMap;

use ovexp::scene::Aabb;
use ovexp::synth::House;
use ovexp::vocab::Vocabulary;
use rayon::prelude::*;

mod common;

/// HM3DSem's per-type room counts: mean per scene and the histogram of 0, 1, 2, 3, 4+.
fn hm3dsem_counts() -> BTreeMap<String, (f64, [f64; 5])> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/vocab/hm3dsem_room_counts.tsv");
    let text = std::fs::read_to_string(path).expect("datasets/vocab/hm3dsem_room_counts.tsv is committed");
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("room_type") && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split('\t').collect();
            let num = |i: usize| f[i].parse::<f64>().expect("numbers in hm3dsem_room_counts.tsv");
            (f[0].to_string(), (num(1), [num(2), num(3), num(4), num(5), num(6)]))
        })
        .collect()
}

/// Horizontal (x–z) gap between two boxes, 0 where they overlap.
fn gap(a: &Aabb, b: &Aabb) -> f32 {
    let dx = (a.min[0] - b.max[0]).max(b.min[0] - a.max[0]).max(0.0);
    let dz = (a.min[2] - b.max[2]).max(b.min[2] - a.max[2]).max(0.0);
    (dx * dx + dz * dz).sqrt()
}

/// (near, total): instances of `what` within `within` metres of an instance of `of`.
fn near(houses: &[House], what: &str, of: &str, within: f32) -> (usize, usize) {
    let mut counts = (0, 0);
    for h in houses {
        let anchors: Vec<&Aabb> = h.instances.iter().filter(|i| i.category.as_deref() == Some(of)).map(|i| &i.bounds).collect();
        for i in h.instances.iter().filter(|i| i.category.as_deref() == Some(what)) {
            counts.1 += 1;
            if anchors.iter().any(|a| gap(a, &i.bounds) <= within) {
                counts.0 += 1;
            }
        }
    }
    counts
}

fn main() {
    let quick = common::quick();
    let seed: u64 = std::env::var("OVEXP_SYNTH_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
    let n = if quick { 12 } else { 60 };
    let vocab = Vocabulary::embedded();
    let houses: Vec<House> = (0..n).into_par_iter().map(|i| ovexp::synth::generate(seed, i, vocab)).collect();
    let reference = hm3dsem_counts();
    let mut tvs = Vec::new();
    for (ty, (ref_mean, ref_hist)) in &reference {
        let per_house: Vec<usize> = houses.iter().map(|h| h.rooms.iter().filter(|r| &r.room_type == ty).count()).collect();
        let mut hist = [0f64; 5];
        for &c in &per_house {
            hist[c.min(4)] += 1.0 / n as f64;
        }
        let tv = 0.5 * hist.iter().zip(ref_hist).map(|(a, b)| (a - b).abs()).sum::<f64>();
        let mean = per_house.iter().sum::<usize>() as f64 / n as f64;
        tvs.push(tv);
        let config = serde_json::json!({"room_type": ty, "houses": n, "seed": seed, "mean_per_house": (mean * 1000.0).round() / 1000.0, "hm3dsem_mean_per_scene": ref_mean});
        common::figure("synth.room_type_tv", config, &[tv], "total variation", 1, "cpu");
    }
    let mean_tv = tvs.iter().sum::<f64>() / tvs.len().max(1) as f64;
    common::figure("synth.room_type_tv_mean", serde_json::json!({"houses": n, "seed": seed, "types": tvs.len()}), &[mean_tv], "total variation", 1, "cpu");
    for (what, of, within) in [("chair", "table", 1.0f32), ("nightstand", "bed", 0.5)] {
        let (k, total) = near(&houses, what, of, within);
        let config = serde_json::json!({"what": what, "near": of, "within_m": within, "instances": total, "houses": n, "seed": seed});
        common::figure("synth.group_fraction", config, &[k as f64 / total.max(1) as f64], "fraction", 1, "cpu");
    }
}
