//! Scene ingestion benchmark: generate a 20 m × 20 m procedural house, write it in HM3DSem
//! format, then time reading the GLB + voxelizing at 5 cm (one thread). Prints one JSON line per
//! figure. Run: `cargo bench --bench scene` (add `-- --quick` for fewer repetitions).

use std::time::Instant;

use ovexp::scene::{self, LoadOptions, SceneSource, SemanticTable};
use ovexp::vocab::Vocabulary;

mod common;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let reps = if quick { 3 } else { 10 };
    let vocab = Vocabulary::embedded();
    let size = ovexp::synth::HouseSize { rooms: 14 };
    let house = ovexp::synth::generate_sized(0, 0, vocab, Some(size));
    let dir = tempfile::tempdir().expect("temporary folder");
    let path = house.write(dir.path()).expect("write house");
    let glb = path.join(format!("{}.semantic.glb", house.id));
    let mb = std::fs::metadata(&glb).map(|m| m.len() as f64 / 1e6).unwrap_or(0.0);
    let src = SceneSource::from_glb(&glb).unwrap();
    let table = SemanticTable::parse(&std::fs::read_to_string(&src.txt).unwrap(), &src.txt).unwrap();
    let mesh = scene::read_glb(&glb, &table).unwrap();
    let mut t_read = Vec::new();
    let mut t_vox = Vec::new();
    let mut t_load = Vec::new();
    for _ in 0..reps {
        let t = Instant::now();
        let m = scene::read_glb(&glb, &table).unwrap();
        t_read.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        let (g, _) = scene::voxelize(&m, &table, 0.05).unwrap();
        t_vox.push(t.elapsed().as_secs_f64());
        std::hint::black_box(g);
        let t = Instant::now();
        std::hint::black_box(scene::load(&src, vocab, &LoadOptions::default()).unwrap());
        t_load.push(t.elapsed().as_secs_f64());
    }
    let config = format!(
        "{{\"house\":\"{}\",\"footprint_m\":[{:.1},{:.1}],\"triangles\":{},\"instances\":{},\"glb_mb\":{:.3},\"voxel_m\":0.05}}",
        house.id,
        house.footprint.width(),
        house.footprint.depth(),
        mesh.triangles.len(),
        house.instances.len(),
        mb
    );
    let config: serde_json::Value = serde_json::from_str(&config).expect("bench config is JSON");
    for (name, v) in [("scene.read_glb", t_read), ("scene.voxelize", t_vox), ("scene.load_total", t_load)] {
        common::figure(name, config.clone(), &v, "s", 1, "cpu");
    }
}
