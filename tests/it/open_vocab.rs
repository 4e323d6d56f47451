//! Open-vocabulary test maps (Eq. 2 of a raw-name dense-feature sensor) against the language
//! maps of the same frames: unseen-split objects reach them with their own embedding (and never
//! a language map); with clean features whose raw names are the category names they coincide
//! with the language map; `ovexp-eval checkpoints --test-maps` scores them as rows of their own.

use std::collections::BTreeSet;
use std::path::Path;

use ovexp::embed::EmbeddingTable;
use ovexp::embed::langmap::ClassWeights;
use ovexp::eval::openvocab::{FeatureSensor, FeatureVocabulary, featured_raw_names, raw_name_table};
use ovexp::mapping::{CategoricalMap, FrameCounts, Level, MapConfig, MapFrame};
use ovexp::scene::{LoadOptions, Scene};
use ovexp::sim::sensor::{CameraConfig, SpanScene, render};
use ovexp::sim::{AgentConfig, NavGrid, Pose};
use ovexp::vocab::{Label, Vocabulary};

fn shipped_table() -> EmbeddingTable {
    EmbeddingTable::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors")).unwrap()
}

fn house(dir: &Path, seed: u64) -> Scene {
    let vocab = Vocabulary::embedded();
    let folder = ovexp::synth::generate(seed, 0, vocab).write(dir).unwrap();
    let src = ovexp::scene::source::discover(&folder).unwrap().remove(0);
    ovexp::scene::load(&src, vocab, &LoadOptions::default()).unwrap()
}

/// The categorical map and the open-vocabulary sensor's map of the same frames: a full turn at
/// each of `spots` start cells of the lowest storey, in one map frame.
fn observe(scene: &Scene, vocabulary: &FeatureVocabulary, spots: usize) -> (CategoricalMap, ovexp::embed::langmap::FeatureCounts) {
    let storey = &scene.storeys[0];
    let nav = NavGrid::for_storey(scene, storey, &AgentConfig::default());
    let spans = SpanScene::from_scene(scene);
    let labels = scene.label_table();
    let cam = CameraConfig::default();
    let cfg = MapConfig { size: 480, ..Default::default() };
    let starts = nav.start_cells();
    let (cx, cz) = nav.center(starts[starts.len() / 2]);
    let frame = MapFrame { center_x: cx, center_z: cz, size: cfg.size, cell: cfg.cell };
    let mut categorical = CategoricalMap::new(frame, Vocabulary::embedded().len());
    let mut sensor = FeatureSensor::new(vocabulary, scene, 7, cfg.size);
    let mut scratch = FrameCounts::default();
    let mut frame_no = 0;
    for s in 0..spots {
        let (x, z) = nav.center(starts[s * starts.len() / spots]);
        let level = Level { feet: nav.height_at(x, z), band: storey.band };
        for i in 0..12 {
            let pose = Pose { x, z, heading: ovexp::sim::wrap_angle(i as f32 * 30f32.to_radians()) };
            let mut hits = Vec::new();
            render(&spans, &cam, pose, level.feet, &mut hits);
            categorical.integrate(&cfg, cam.camera_height, &hits, &labels, level, (x, z), &mut scratch);
            sensor.observe(&hits, frame_no, &cfg, &frame, level);
            frame_no += 1;
        }
    }
    (categorical, sensor.counts)
}

#[test]
fn an_unseen_split_object_reaches_the_open_vocabulary_map_with_its_raw_names_embedding_and_never_the_language_map() {
    let dir = tempfile::tempdir().unwrap();
    let vocab = Vocabulary::embedded();
    let scene = house(dir.path(), 3);
    let names = featured_raw_names(scene.objects.iter().map(|o| (o.id, o.raw_name.as_str())), vocab);
    let (raw, embedded) = raw_name_table(&shipped_table(), &names, None, &dir.path().join("cache.safetensors")).unwrap();
    assert_eq!(embedded, 0, "the procedural raw names ship with the toolkit");
    let vocabulary = FeatureVocabulary::new(&raw, shipped_table().get("other").unwrap(), None, 0);
    let (categorical, counts) = observe(&scene, &vocabulary, 8);
    let ov = counts.class_weights(&categorical, vocabulary.background());
    let lang = ClassWeights::from_map(&categorical);
    let unseen: Vec<_> = scene.objects.iter().filter(|o| matches!(o.label, Label::Unseen(_))).collect();
    let mut shown = 0;
    for o in &unseen {
        let row = vocabulary.row_of(&scene.id, o.id, &o.raw_name).expect("every unseen object has a feature row");
        assert_eq!(&vocabulary.table[row as usize * raw.dim..(row as usize + 1) * raw.dim], raw.get(&o.raw_name).unwrap(), "its row is its raw name's embedding");
        let cells: BTreeSet<u32> = ov.entries.iter().filter(|e| e.1 as u32 == row).map(|e| e.0).collect();
        if cells.is_empty() {
            continue;
        }
        shown += 1;
        // the language map has only training categories and `other` there: no class of the
        // unseen split, whose objects it draws as `other`
        for e in lang.entries.iter().filter(|e| cells.contains(&e.0)) {
            assert!((e.1 as usize) <= categorical.categories, "class {} is not of the language map", e.1);
        }
        let other_or_training: usize = lang.entries.iter().filter(|e| cells.contains(&e.0)).count();
        assert!(other_or_training > 0, "the object's cells are explored on the language map too");
    }
    assert!(shown > 0, "the frames show some of the house's {} unseen-split objects", unseen.len());
}

#[test]
fn with_clean_features_named_as_their_categories_the_open_vocabulary_map_is_the_language_map_where_a_cell_holds_one_class() {
    let dir = tempfile::tempdir().unwrap();
    let vocab = Vocabulary::embedded();
    let mut scene = house(dir.path(), 5);
    // every training-category instance named as its category, every other object unnamed
    let table = shipped_table();
    for o in scene.objects.iter_mut() {
        o.raw_name = match o.label {
            Label::Category(k) => vocab.categories()[k as usize].name.clone(),
            Label::Structural => o.raw_name.clone(),
            _ => "an unnamed thing".into(),
        };
    }
    let names: BTreeSet<String> = vocab.categories().iter().map(|c| c.name.clone()).collect();
    let raw = EmbeddingTable::new(names.iter().cloned().collect(), names.iter().flat_map(|n| table.get(n).unwrap().to_vec()).collect(), table.dim, &table.encoder, &table.weights_sha256, &table.prompt, true, "test").unwrap();
    let vocabulary = FeatureVocabulary::new(&raw, table.get("other").unwrap(), None, 0);
    let (categorical, counts) = observe(&scene, &vocabulary, 6);
    let ov = counts.class_weights(&categorical, vocabulary.background());
    let lang = ClassWeights::from_map(&categorical);
    assert_eq!((&ov.obstacle, &ov.explored), (&lang.obstacle, &lang.explored), "the same planes");
    let class_name = |open: bool, k: u16| -> String {
        if open {
            if k as usize == vocabulary.background() { "other".into() } else { vocabulary.names[k as usize].clone() }
        } else if k as usize == categorical.categories {
            "other".into()
        } else {
            vocab.categories()[k as usize].name.clone()
        }
    };
    let per_cell = |w: &ClassWeights, open: bool| {
        let mut m: std::collections::BTreeMap<u32, Vec<(String, f32)>> = Default::default();
        for &(c, k, v) in &w.entries {
            m.entry(c).or_default().push((class_name(open, k), v));
        }
        m.values_mut().for_each(|v| v.sort_by(|a, b| a.0.cmp(&b.0)));
        m
    };
    let (a, b) = (per_cell(&ov, true), per_cell(&lang, false));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "the same cells carry a feature or `other`");
    let (mut single, mut mixed) = (0, 0);
    for (cell, x) in &a {
        let y = &b[cell];
        let names = |v: &[(String, f32)]| v.iter().map(|p| p.0.clone()).collect::<Vec<_>>();
        assert_eq!(names(x), names(y), "cell {cell}: the same classes");
        if y.len() == 1 {
            assert!((x[0].1 - y[0].1).abs() < 1e-6, "cell {cell}: {x:?} vs {y:?}");
            single += 1;
        } else {
            // Eq. 2's mean weighs by points, the categorical map by its per-frame maximum
            mixed += 1;
        }
    }
    assert!(single > 200 && single > 10 * mixed, "{single} single-class cells, {mixed} mixed");
}

#[test]
fn checkpoints_score_open_vocabulary_test_maps_as_rows_of_their_own() {
    let dir = tempfile::tempdir().unwrap();
    let (_, run) = crate::eval_cli::tiny_run(dir.path());
    let out = dir.path().join("eval");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-eval"))
        .args(["checkpoints", run.to_str().unwrap(), "--episodes", "2", "--offline-cases", "3", "--renders", "0", "--out", out.to_str().unwrap()])
        .args(["--test-maps", "language,open-vocabulary,open-vocabulary-noisy", "--feature-noise-cosine", "0.5"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("eval.json")).unwrap()).unwrap();
    assert_eq!(report["test_maps"], serde_json::json!(["language", "open-vocabulary", "open-vocabulary-noisy"]));
    assert_eq!(report["feature_noise"]["cosine"], 0.5);
    assert!(report["raw_names"]["names"].as_u64().unwrap() > 10 && report["raw_names"]["embedded_now"] == 0, "{}", report["raw_names"]);
    let rows = report["rows"].as_array().unwrap();
    for m in ["epoch-000", "epoch-000 open-vocabulary", "epoch-000 open-vocabulary-noisy"] {
        let mine: Vec<_> = rows.iter().filter(|r| r["method"] == m).collect();
        assert_eq!(mine.len(), 2, "{m}: a row per goal split");
        assert!(mine.iter().all(|r| r["nav"]["episodes"] == 2), "{m}");
        // offline metrics read stored categorical maps: the open-vocabulary rows have none
        assert_eq!(mine.iter().all(|r| r["offline"].is_null()), m != "epoch-000", "{m}");
    }
    // FBE, which reads no semantic map, is the same episode by episode whatever the test maps
    let fbe = |r: &serde_json::Value| r["results"].as_array().unwrap().iter().filter(|x| x["policy"] == "fbe").map(|x| x["steps"].clone()).collect::<Vec<_>>();
    let lang_only = dir.path().join("eval-lang");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-eval"))
        .args(["checkpoints", run.to_str().unwrap(), "--episodes", "2", "--offline-cases", "3", "--renders", "0", "--out", lang_only.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success());
    let other: serde_json::Value = serde_json::from_slice(&std::fs::read(lang_only.join("eval.json")).unwrap()).unwrap();
    assert_eq!(fbe(&report), fbe(&other));
    assert_eq!(other["test_maps"], serde_json::json!(["language"]));
    assert!(other.get("raw_names").is_none());
    // a bad name is refused with the names to give
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-eval")).args(["checkpoints", run.to_str().unwrap(), "--test-maps", "vision"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("open-vocabulary-noisy"), "{err}");
}
