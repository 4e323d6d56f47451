//! Writes the small seed corpora under `fuzz/corpus/<target>/seed-*` (run once, from `fuzz/`:
//! `cargo +nightly run --release --bin make_seeds`); the seeds are committed.

use std::path::Path;

use ovexp::mapping::{CategoricalMap, MapFrame};
use ovexp::scene::Aabb;
use ovexp::sim::Pose;

fn put(target: &str, name: &str, bytes: &[u8]) {
    let dir = Path::new("corpus").join(target);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(format!("seed-{name}")), bytes).unwrap();
}

fn main() {
    let txt = "HM3D Semantic Annotations\n1,FF0000,\"chair\",0\n2,00FF00,\"wall\",0\n3,0000FF,\"floor\",1\n";
    put("semantic_txt", "three", txt.as_bytes());
    put("semantic_txt", "quoted", b"HM3D Semantic Annotations\n1,AB12CD,\"tv, monitor\",-1\n");
    // a floor slab and a chair box in two nodes
    let floor = [Aabb { min: [0.0, -0.05, 0.0], max: [2.0, 0.0, 2.0] }];
    let chair = [Aabb { min: [0.5, 0.0, 0.5], max: [0.9, 0.9, 0.9] }];
    let parts = [ovexp::synth::glb_writer::Part { node: 0, color: 0x0000FF, boxes: &floor }, ovexp::synth::glb_writer::Part { node: 1, color: 0xFF0000, boxes: &chair }];
    put("glb", "two-boxes", &ovexp::synth::glb_writer::write_glb(&["room0".into(), "room1".into()], &[[0.0; 3], [0.2, 0.0, 0.0]], &parts));
    // a two-snapshot record
    let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: 32, cell: 0.05 };
    let mut a = CategoricalMap::new(frame, 3);
    for c in (0..1024).step_by(5) {
        a.explored[c] = 255;
    }
    a.obstacle[40] = 200;
    a.semantic.insert((41, 2), 255);
    let mut b = a.clone();
    b.explored[3] = 255;
    b.semantic.insert((3, 0), 128);
    let mut enc = ovexp::store::RecordEncoder::new(frame, 3);
    enc.push(25, &a);
    enc.push(50, &b);
    let pose = Pose { x: 0.0, z: 0.0, heading: 0.5 };
    let rec = enc.finish(&b, &[pose, pose], 3);
    let mut frame_mode = vec![0u8];
    frame_mode.extend_from_slice(&rec);
    put("shard_record", "frame", &frame_mode);
    let mut payload = vec![1u8];
    payload.extend(zstd::decode_all(&rec[..]).unwrap());
    put("shard_record", "payload", &payload);
    // a tiny dataset's manifest
    let dir = tempfile::tempdir().unwrap();
    let mut c = ovexp::factory::GenerateConfig::default();
    c.steps = 50;
    c.inputs_until = 50;
    c.episodes_per_scene = 1;
    c.map.size = 96;
    c.min_explored_cells = 10;
    let job = ovexp::factory::GenerateJob { config: c, scenes: None, houses: 1, out: dir.path().join("ds"), part: None, progress: false };
    ovexp::factory::generate(&job, ovexp::vocab::Vocabulary::embedded()).unwrap();
    put("manifest", "one-episode", &std::fs::read(dir.path().join("ds/manifest.json")).unwrap());
    // a three-name embedding table
    let table = ovexp::embed::EmbeddingTable::new(vec!["chair".into(), "bed".into(), "other".into()], (0..12).map(|i| i as f32 / 12.0).collect(), 4, "seed", "0", "{}", false, "make_seeds").unwrap();
    put("embedding_table", "three", &table.to_bytes());
    // a small checkpoint (the fuzz target's configuration)
    let cfg = ovexp::model::ModelConfig { patch_dim: 16, hidden: 8, heads: 2, feed_forward: 16, crop: 32, decoder_channels: [8, 4], ..Default::default() };
    let model = cfg.init(&burn::tensor::Device::flex());
    let p = dir.path().join("c.safetensors");
    ovexp::model::checkpoint::save(&model, &p).unwrap();
    put("checkpoint", "small", &std::fs::read(&p).unwrap());
    put("train_toml", "demo", &std::fs::read("../train_configs/demo.toml").unwrap());
    put("train_toml", "paper", &std::fs::read("../train_configs/paper.toml").unwrap());
    let ep = r#"{"episodes":[{"episode_id":"0","scene_id":"hm3d/val/00800-A/A.basis.glb","start_position":[1.0,0.0,2.0],"start_rotation":[0,0.5,0,0.866],"object_category":"chair","info":{"geodesic_distance":3.0}}],"goals_by_category":{"A.basis.glb_chair":[{"object_id":3,"position":[0,0.5,0],"view_points":[]}]},"category_to_task_category_id":{"chair":0}}"#;
    put("objectnav_episodes", "one", ep.as_bytes());
    println!("seeds written under fuzz/corpus/");
}
