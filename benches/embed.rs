//! Language-map benchmark (paper Eq. 1): class weights S of a 960×960 categorical map (the
//! folded N-channel form the patch embedding consumes), dense crops of it, the explicit
//! C-channel language map of a crop, and loading the shipped embedding table. One JSON line per
//! figure. Run: `cargo bench --bench embed [-- --quick]`.

use std::time::Instant;

use ovexp::embed::langmap::{ClassWeights, class_table, language_map};
use ovexp::factory::{EpisodeWorld, GenerateConfig, run_episode};
use ovexp::scene::{self, LoadOptions, SceneSource};
use ovexp::sim::NavGrid;
use ovexp::sim::sensor::SpanScene;
use ovexp::vocab::Vocabulary;

fn time<T>(reps: usize, mut f: impl FnMut() -> T) -> Vec<f64> {
    (0..reps)
        .map(|_| {
            let t = Instant::now();
            std::hint::black_box(f());
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect()
}

mod common;

fn line(name: &str, config: &str, v: Vec<f64>) {
    common::figure(name, serde_json::from_str(config).expect("bench configs are JSON"), &v, "ms", 1, "cpu");
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let reps = if quick { 3 } else { 10 };
    let vocab = Vocabulary::embedded();
    let dir = tempfile::tempdir().unwrap();
    let house = ovexp::synth::generate(0, 1, vocab);
    let path = house.write(dir.path()).unwrap();
    let src = SceneSource::from_glb(&path.join(format!("{}.semantic.glb", house.id))).unwrap();
    let sc = scene::load(&src, vocab, &LoadOptions::default()).unwrap();
    let cfg = GenerateConfig::default();
    let nav = NavGrid::build(&sc, &cfg.agent);
    let spans = SpanScene::from_scene(&sc);
    let labels = sc.label_table();
    let world = EpisodeWorld { scene: &sc, nav: &nav, spans: &spans, labels: &labels, categories: vocab.len() };
    let rec = run_episode(&world, &cfg, &house.id, 0).unwrap().record;
    let maps = ovexp::store::decode_record(&rec).unwrap();
    let map = maps.snapshots.last().unwrap();
    let table_path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors");
    let table = ovexp::embed::EmbeddingTable::load(&table_path).unwrap();
    let names: Vec<String> = vocab.categories().iter().map(|c| c.name.clone()).collect();
    let e = class_table(&table, &names, vocab.other()).unwrap();
    let config = format!(
        "{{\"map\":{},\"categories\":{},\"explored_cells\":{},\"category_entries\":{},\"dim\":{}}}",
        map.frame.size,
        vocab.len(),
        map.explored_cells(),
        map.semantic.len(),
        table.dim
    );
    line("langmap.class_weights_960", &config, time(reps, || ClassWeights::from_map(map)));
    let s = ClassWeights::from_map(map);
    let c0 = 480 - 120;
    line("langmap.folded_dense_crop_240", &config, time(reps, || s.dense_crop(c0, c0, 240, 240)));
    line("langmap.explicit_language_map_crop_240", &config, time(reps, || language_map(&s, &e, table.dim, c0, c0, 240, 240)));
    line("embed.table_load", &config, time(reps, || ovexp::embed::EmbeddingTable::load(&table_path).unwrap()));
}
