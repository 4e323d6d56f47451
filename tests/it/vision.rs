//! Vision maps (Eq. 2) from rendered RGB-D frames against the categorical mapper on the same
//! frames: the producer the Python package's `VisionMap` runs.

use ovexp::embed::langmap::VisionMapper;
use ovexp::mapping::{CategoricalMap, FrameCounts, Level, MapConfig, MapFrame};
use ovexp::scene::LoadOptions;
use ovexp::sim::sensor::{CameraConfig, SpanScene, render};
use ovexp::sim::{AgentConfig, NavGrid, Pose};
use ovexp::vocab::{Label, Vocabulary};

#[test]
fn vision_map_of_one_hot_label_features_matches_the_categorical_map_of_the_same_frames() {
    let dir = tempfile::tempdir().unwrap();
    let vocab = Vocabulary::embedded();
    let folder = ovexp::synth::generate(1, 0, vocab).write(dir.path()).unwrap();
    let src = ovexp::scene::source::discover(&folder).unwrap().remove(0);
    let scene = ovexp::scene::load(&src, vocab, &LoadOptions::default()).unwrap();
    let storey = &scene.storeys[0];
    let nav = NavGrid::for_storey(&scene, storey, &AgentConfig::default());
    let spans = SpanScene::from_scene(&scene);
    let labels = scene.label_table();
    let n = vocab.len();
    let cam = CameraConfig::default();
    let cfg = MapConfig { size: 480, ..Default::default() };
    let (x, z) = nav.center(nav.start_cells()[nav.start_cells().len() / 2]);
    let frame = MapFrame { center_x: x, center_z: z, size: cfg.size, cell: cfg.cell };
    let level = Level { feet: nav.height_at(x, z), band: storey.band };
    let mut categorical = CategoricalMap::new(frame, n);
    let mut scratch = FrameCounts::default();
    let mut vision = VisionMapper::new(frame, cfg, cam, n + 1, "one-hot labels");
    let (w, h) = (cam.width, cam.height);
    for i in 0..12 {
        let pose = Pose { x, z, heading: ovexp::sim::wrap_angle(i as f32 * 30f32.to_radians()) };
        let mut hits = Vec::new();
        render(&spans, &cam, pose, level.feet, &mut hits);
        categorical.integrate(&cfg, cam.camera_height, &hits, &labels, level, (x, z), &mut scratch);
        let mut depth = vec![0f32; w * h];
        let mut features = vec![0f32; w * h * (n + 1)];
        for hit in &hits {
            depth[hit.pixel as usize] = hit.depth;
            let k = match labels.get(hit.id as usize) {
                Some(Label::Category(k)) => *k as usize,
                _ => n,
            };
            features[hit.pixel as usize * (n + 1) + k] = 1.0;
        }
        vision.update(&features, h, w, &depth, pose, level).unwrap();
    }
    let cells = cfg.size * cfg.size;
    let same = |a: &[u8], b: &[f32]| (0..cells).filter(|&c| (a[c] as f32 / 255.0 - b[c]).abs() < 1e-6).count() as f64 / cells as f64;
    let explored_same = same(&categorical.explored, &vision.acc.explored);
    let obstacle_same = same(&categorical.obstacle, &vision.acc.obstacle);
    assert!(explored_same > 0.998 && obstacle_same > 0.998, "planes agree on {explored_same:.4} / {obstacle_same:.4} of the cells");
    // every cell the mapper labelled with category k holds some of k's one-hot feature
    let labelled: Vec<(u32, u16)> = categorical.semantic.keys().copied().collect();
    assert!(labelled.len() > 40, "the frames show categories ({} cells)", labelled.len());
    let found = labelled.iter().filter(|&&(c, k)| vision.acc.mean[k as usize * cells + c as usize] > 0.0).count();
    assert!(found as f64 >= 0.99 * labelled.len() as f64, "{found} of {} labelled cells carry their category's feature", labelled.len());
    // and the means are means: the one-hot features of a cell sum to 1
    for c in (0..cells).filter(|&c| vision.acc.count[c] > 0) {
        let total: f32 = (0..=n).map(|k| vision.acc.mean[k * cells + c]).sum();
        assert!((total - 1.0).abs() < 1e-4, "cell {c}: {total}");
    }
}
