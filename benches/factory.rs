//! Map-factory benchmark: simulator steps/s (sensor 160×120 + mapping + exploration) on one
//! thread and on all threads, and bytes per stored 960×960 map against PEANUT's storage
//! (`numpy.savez_compressed` of the dense uint8 array = DEFLATE at zlib's default level).
//! Prints one JSON line per figure. Run: `cargo bench --bench factory [-- --quick]`.

use std::io::Write;
use std::time::Instant;

use ovexp::factory::{EpisodeWorld, GenerateConfig, run_episode};
use ovexp::scene::{self, LoadOptions, SceneSource};
use ovexp::sim::NavGrid;
use ovexp::sim::sensor::SpanScene;
use ovexp::vocab::Vocabulary;
use rayon::prelude::*;

mod common;

fn line(name: &str, config: &str, v: &[f64], unit: &str, threads: usize) {
    common::figure(name, serde_json::from_str(config).expect("bench configs are JSON"), v, unit, threads, "cpu");
}

/// A procedural house written to `dir` and loaded, with what an episode needs.
struct Loaded {
    house: ovexp::synth::House,
    scene: ovexp::scene::Scene,
    nav: NavGrid,
    spans: SpanScene,
    labels: Vec<ovexp::vocab::Label>,
}

impl Loaded {
    fn new(seed: u64, index: usize, dir: &std::path::Path, vocab: &Vocabulary, cfg: &GenerateConfig) -> Self {
        let house = ovexp::synth::generate(seed, index, vocab);
        let path = house.write(dir).expect("write house");
        let src = SceneSource::from_glb(&path.join(format!("{}.semantic.glb", house.id))).unwrap();
        let scene = scene::load(&src, vocab, &LoadOptions::default()).unwrap();
        let nav = NavGrid::build(&scene, &cfg.agent);
        let (spans, labels) = (SpanScene::from_scene(&scene), scene.label_table());
        Loaded { house, scene, nav, spans, labels }
    }

    fn world(&self, vocab: &Vocabulary) -> EpisodeWorld<'_> {
        EpisodeWorld { scene: &self.scene, nav: &self.nav, spans: &self.spans, labels: &self.labels, categories: vocab.len() }
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let vocab = Vocabulary::embedded();
    let cfg = GenerateConfig { steps: if quick { 100 } else { 500 }, ..GenerateConfig::default() };
    let dir = tempfile::tempdir().expect("temporary folder");
    let loaded = Loaded::new(0, 1, dir.path(), vocab, &cfg);
    let (house, world) = (&loaded.house, loaded.world(vocab));
    let config = format!(
        "{{\"house\":\"{}\",\"footprint_m\":[{:.1},{:.1}],\"camera\":[{},{}],\"map\":{},\"steps\":{}}}",
        house.id,
        house.footprint.width(),
        house.footprint.depth(),
        cfg.camera.width,
        cfg.camera.height,
        cfg.map.size,
        cfg.steps
    );
    let episodes = if quick { 2 } else { 4 };
    // One thread.
    let mut one = Vec::new();
    let mut outputs = Vec::new();
    for e in 0..episodes {
        let t = Instant::now();
        let o = run_episode(&world, &cfg, &house.id, e).unwrap();
        one.push(o.steps as f64 / t.elapsed().as_secs_f64());
        outputs.push(o);
    }
    line("factory.steps_per_s", &config, &one, "steps/s", 1);
    // All threads: episodes in parallel.
    let threads = rayon::current_num_threads();
    let mut all = Vec::new();
    for _ in 0..if quick { 1 } else { 2 } {
        let t = Instant::now();
        let steps: usize = (0..(episodes as u32 * threads as u32)).into_par_iter().map(|e| run_episode(&world, &cfg, &house.id, 100 + e).unwrap().steps).sum();
        all.push(steps as f64 / t.elapsed().as_secs_f64());
    }
    line("factory.steps_per_s", &config, &all, "steps/s", threads);
    let m1 = one.iter().sum::<f64>() / one.len() as f64;
    let mt = all.iter().sum::<f64>() / all.len() as f64;
    line("factory.thread_speedup", &config, &[mt / m1], "x", threads);
    // Storage: bytes per stored map (record bytes / maps) and the dense DEFLATE equivalent.
    let mut ours = Vec::new();
    let mut peanut = Vec::new();
    let mut dense_mb = Vec::new();
    for o in &outputs {
        let maps = ovexp::store::decode_record(&o.record).unwrap();
        ours.push(o.record.len() as f64 / (maps.snapshots.len() + 1) as f64);
        for m in maps.snapshots.iter().take(if quick { 1 } else { 3 }) {
            let dense = m.to_dense();
            dense_mb.push(dense.len() as f64 / 1e6);
            let mut enc = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::default());
            enc.write_all(&dense).unwrap();
            peanut.push(enc.finish().unwrap().len() as f64);
        }
    }
    // A final map encoded on its own (no earlier snapshot to delta against).
    let mut alone = Vec::new();
    for o in &outputs {
        let maps = ovexp::store::decode_record(&o.record).unwrap();
        let last = maps.snapshots.last().unwrap();
        let mut enc = ovexp::store::RecordEncoder::new(maps.frame, maps.categories);
        enc.push(500, last);
        let empty = ovexp::mapping::CategoricalMap::new(maps.frame, maps.categories);
        alone.push(enc.finish(&empty, &[], cfg.zstd_level).len() as f64);
    }
    // Encode and decode throughput, in MB of the dense (N+2)×M×M maps per second: an episode's
    // snapshots delta-encoded + zstd (what the factory writes), and decoded back (what the
    // loader reads), median of repetitions over the episodes.
    let (mut enc_mbs, mut dec_mbs) = (Vec::new(), Vec::new());
    for o in &outputs {
        let maps = ovexp::store::decode_record(&o.record).unwrap();
        let n_maps = maps.snapshots.len() + 1;
        let dense_mb = n_maps as f64 * ((maps.categories + 2) * maps.frame.size * maps.frame.size) as f64 / 1e6;
        for _ in 0..if quick { 1 } else { 3 } {
            let t = Instant::now();
            let mut enc = ovexp::store::RecordEncoder::new(maps.frame, maps.categories);
            for (m, &step) in maps.snapshots.iter().zip(&maps.steps) {
                enc.push(step, m);
            }
            let bytes = enc.finish(&maps.ground_truth, &maps.trajectory, cfg.zstd_level);
            enc_mbs.push(dense_mb / t.elapsed().as_secs_f64());
            let t = Instant::now();
            let back = ovexp::store::decode_record(&bytes).unwrap();
            dec_mbs.push(dense_mb / t.elapsed().as_secs_f64());
            assert_eq!(back.snapshots.len(), maps.snapshots.len());
        }
    }
    line("store.encode_dense_mb_per_s", &config, &enc_mbs, "MB/s", 1);
    line("store.decode_dense_mb_per_s", &config, &dec_mbs, "MB/s", 1);
    line("store.bytes_per_map", &config, &ours, "bytes", 1);
    line("store.bytes_per_standalone_final_map", &config, &alone, "bytes", 1);
    line("store.peanut_savez_bytes_per_map", &config, &peanut, "bytes", 1);
    line("store.dense_mb_per_map", &config, &dense_mb, "MB", 1);
    coverage(vocab, &cfg, quick);
}

/// Floor coverage (explored ∩ navigable floor ÷ floor, [`ovexp::plan::floor_coverage`]) of the
/// factory's episodes over a fixed set of procedural houses (the first 12 of seed 7, or of
/// `$OVEXP_COVERAGE_SEED`; 4 episodes each): the distribution's minimum, p10 and median.
fn coverage(vocab: &Vocabulary, cfg: &GenerateConfig, quick: bool) {
    let (houses, episodes) = if quick { (2, 2) } else { (12, 4) };
    let seed: u64 = std::env::var("OVEXP_COVERAGE_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(7);
    let dir = tempfile::tempdir().expect("temporary folder");
    let mut values: Vec<f64> = (0..houses)
        .into_par_iter()
        .flat_map_iter(|i| {
            let loaded = Loaded::new(seed, i, dir.path(), vocab, cfg);
            let world = loaded.world(vocab);
            (0..episodes).map(|e| run_episode(&world, cfg, &loaded.house.id, e).unwrap().entry.floor_coverage as f64).collect::<Vec<_>>()
        })
        .collect();
    values.sort_by(f64::total_cmp);
    let config = format!("{{\"houses\":{houses},\"house_seed\":{seed},\"episodes_per_house\":{episodes},\"steps\":{}}}", cfg.steps);
    line("factory.floor_coverage", &config, &values, "fraction", rayon::current_num_threads());
    let p10 = values[((values.len() as f64 * 0.1).floor() as usize).min(values.len() - 1)];
    line("factory.floor_coverage_p10", &config, &[p10], "fraction", rayon::current_num_threads());
}
