//! `ovexp-train fit` on a tiny generated dataset: the loss goes down, checkpoints and metrics are
//! written, and bad configs fail before training with a clear error.

use std::path::{Path, PathBuf};

use ovexp::train::{FitJob, TrainConfig};
use ovexp::vocab::Vocabulary;

fn tiny_dataset(dir: &Path) {
    crate::util::tiny_dataset(dir, 3);
}

fn tiny_config(data: &Path) -> TrainConfig {
    let mut cfg = TrainConfig::default();
    cfg.data.dir = data.to_path_buf();
    cfg.data.table = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors");
    cfg.data.augment = ovexp::train::data::AugmentConfig { flip: false, rotate: false, random_crop: false };
    cfg.model = ovexp::model::ModelConfig { patch_dim: 32, hidden: 16, heads: 2, feed_forward: 32, dropout: 0.0, crop: 96, decoder_channels: [16, 8], ..Default::default() };
    cfg.optim.batch_size = 4;
    cfg.optim.lr = 5e-3;
    cfg.optim.epochs = 8;
    cfg
}

#[test]
fn loss_decreases_on_a_tiny_dataset_and_artifacts_are_written() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let out = tempfile::tempdir().unwrap();
    let job =
        FitJob { config: tiny_config(data.path()), out: out.path().to_path_buf(), max_steps: Some(40), progress: false, resume: false, overwrite: false, device: "flex".into() };
    let r = ovexp::train::fit(&job, Vocabulary::embedded()).unwrap();
    assert_eq!(r.steps, 40);
    let metrics = std::fs::read_to_string(out.path().join("metrics.jsonl")).unwrap();
    let losses: Vec<f64> = metrics.lines().map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["train_loss"].as_f64().unwrap()).collect();
    assert!(losses.len() >= 2, "{metrics}");
    assert!(losses.last().unwrap() < &(losses[0] * 0.9), "epoch losses {losses:?} do not decrease");
    for f in ["config.json", "last.safetensors", "best.safetensors", "epoch-000.safetensors"] {
        assert!(out.path().join(f).exists(), "{f}");
    }
    // the checkpoint loads back with the recorded model config
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.path().join("config.json")).unwrap()).unwrap();
    let model_cfg: ovexp::model::ModelConfig = serde_json::from_value(meta["model"].clone()).unwrap();
    ovexp::model::checkpoint::load(&out.path().join("last.safetensors"), &model_cfg, &burn::tensor::Device::flex()).unwrap();
    assert_eq!(meta["encoder"], "sentence-transformers/all-MiniLM-L6-v2");
}

#[test]
fn bad_configs_fail_before_training() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let run = |cfg: TrainConfig| {
        let out = tempfile::tempdir().unwrap();
        ovexp::train::fit(
            &FitJob { config: cfg, out: out.path().to_path_buf(), max_steps: Some(1), progress: false, resume: false, overwrite: false, device: "flex".into() },
            Vocabulary::embedded(),
        )
        .unwrap_err()
        .to_string()
    };
    let mut c = tiny_config(data.path());
    c.model.crop = 100;
    assert!(run(c).contains("multiple of model.patch"));
    let mut c = tiny_config(data.path());
    c.model.crop = 480;
    assert!(run(c).contains("larger than the dataset"));
    let mut c = tiny_config(data.path());
    c.data.exclude = Some("nonexistent".into());
    assert!(run(c).contains("unknown goal split"));
    let mut c = tiny_config(data.path());
    c.model.embed_dim = 512;
    assert!(run(c).contains("embed_dim"));
    let mut c = tiny_config(data.path());
    c.data.hide_goal = 1.5;
    assert!(run(c).contains("data.hide_goal is 1.5"));
    let mut c = tiny_config(data.path());
    c.data.goal_noise = -0.5;
    assert!(run(c).contains("data.goal_noise is -0.5"));
    let mut c = tiny_config(data.path());
    c.data.target_radius = f64::NAN;
    assert!(run(c).contains("data.target_radius is NaN m"));
    let mut c = tiny_config(data.path());
    c.data.target_room = 2.0;
    assert!(run(c).contains("data.target_room is 2"));
    let mut c = tiny_config(data.path());
    c.data.target_room = 0.5;
    c.data.target = ovexp::train::data::TargetKind::VisibleGoal;
    assert!(run(c).contains("set data.target_room = 0"));
    // TOML errors name the file
    let f = data.path().join("bad.toml");
    std::fs::write(&f, "[model]\ncrop = \"big\"\n").unwrap();
    assert!(TrainConfig::load(&f).unwrap_err().to_string().contains("bad.toml"));
    // the shipped configs parse
    for name in ["paper.toml", "demo.toml", "cpu.toml"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("train_configs").join(name);
        let c = TrainConfig::load(&p).unwrap();
        c.model.validate().unwrap();
    }
    // an unknown backend, and ndarray (burn-ndarray, kept selectable) runs a step
    let out = tempfile::tempdir().unwrap();
    let e = ovexp::train::fit(
        &FitJob { config: tiny_config(data.path()), out: out.path().to_path_buf(), max_steps: Some(1), progress: false, resume: false, overwrite: false, device: "tpu".into() },
        Vocabulary::embedded(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("unknown device"), "{e}");
    ovexp::train::fit(
        &FitJob { config: tiny_config(data.path()), out: out.path().to_path_buf(), max_steps: Some(1), progress: false, resume: false, overwrite: false, device: "ndarray".into() },
        Vocabulary::embedded(),
    )
    .unwrap();
    // the open-vocabulary setting trains without its held-out goals
    let mut c = tiny_config(data.path());
    c.data.exclude = Some("objectnav6".into());
    let out = tempfile::tempdir().unwrap();
    ovexp::train::fit(
        &FitJob { config: c, out: out.path().to_path_buf(), max_steps: Some(2), progress: false, resume: false, overwrite: false, device: "flex".into() },
        Vocabulary::embedded(),
    )
    .unwrap();
}

/// Separate processes, as a user runs it (burn's device RNG is per process; tests in this binary
/// run concurrently and would interleave its draws).
#[test]
fn resume_equals_an_uninterrupted_run() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let mut cfg = tiny_config(data.path());
    cfg.optim.epochs = 3;
    cfg.model.dropout = 0.1; // dropout must replay exactly too
    cfg.data.augment = ovexp::train::data::AugmentConfig::default();
    let cfg_path = data.path().join("tiny.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let fit = |out: &Path, extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-train")).arg("fit").arg(&cfg_path).arg("--out").arg(out).args(extra).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let full = tempfile::tempdir().unwrap();
    fit(full.path(), &[]);
    // interrupted after the first epoch, then resumed
    let ds = ovexp::store::Dataset::open(data.path()).unwrap();
    let per_epoch = ds.samples(Some("train")).len().div_ceil(cfg.optim.batch_size).to_string();
    let part = tempfile::tempdir().unwrap();
    fit(part.path(), &["--max-steps", &per_epoch]);
    fit(part.path(), &["--resume"]);
    let a = std::fs::read(full.path().join("last.safetensors")).unwrap();
    let b = std::fs::read(part.path().join("last.safetensors")).unwrap();
    assert!(a == b, "resumed weights differ from the uninterrupted run");
    let lines = |p: &Path| std::fs::read_to_string(p.join("metrics.jsonl")).unwrap().lines().count();
    assert_eq!(lines(full.path()), 3);
    assert_eq!(lines(part.path()), 3);
    // a resume whose metrics.jsonl holds a damaged record is refused, naming the file and line
    let damaged = tempfile::tempdir().unwrap();
    fit(damaged.path(), &["--max-steps", &per_epoch]);
    let m = damaged.path().join("metrics.jsonl");
    let text = std::fs::read_to_string(&m).unwrap();
    std::fs::write(&m, text.replacen("\"epoch\"", "\"ep0ch", 1)).unwrap();
    let c2 = cfg.clone();
    let e = ovexp::train::fit(
        &FitJob { config: c2, out: damaged.path().to_path_buf(), max_steps: None, progress: false, resume: true, overwrite: false, device: "flex".into() },
        Vocabulary::embedded(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("metrics.jsonl") && e.contains("line 1"), "{e}");
    // a different config is refused
    let mut other = cfg.clone();
    other.optim.lr = 1e-2;
    let e = ovexp::train::fit(
        &FitJob { config: other, out: part.path().to_path_buf(), max_steps: None, progress: false, resume: true, overwrite: false, device: "flex".into() },
        Vocabulary::embedded(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("different config"), "{e}");
}

/// SIGKILL at seeded random moments (mid-epoch) and aborts injected right before the atomic
/// renames of `state.json` and `last.safetensors`; every restart uses `--resume`. The final
/// weights equal an uninterrupted run, every checkpoint on disk loads, no temporary file stays.
#[test]
fn a_killed_fit_resumes_to_the_same_weights_and_leaves_no_corrupt_checkpoint() {
    use rand::{RngExt, SeedableRng};
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let mut cfg = tiny_config(data.path());
    cfg.optim.epochs = 3;
    cfg.model.dropout = 0.1;
    let cfg_path = data.path().join("tiny.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let fit = |out: &Path, resume: bool| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-train"));
        c.arg("fit").arg(&cfg_path).arg("--out").arg(out).stderr(std::process::Stdio::null()).stdout(std::process::Stdio::null());
        if resume {
            c.arg("--resume");
        }
        c
    };
    let full = tempfile::tempdir().unwrap();
    assert!(fit(full.path(), false).status().unwrap().success());
    let out = tempfile::tempdir().unwrap();
    let all_checkpoints_load = |stage: &str| {
        let mut dirs = vec![out.path().to_path_buf()];
        while let Some(d) = dirs.pop() {
            for e in std::fs::read_dir(&d).unwrap().flatten() {
                let p = e.path();
                let name = e.file_name().to_string_lossy().into_owned();
                // a killed process leaves its temporary file; the next run removes it
                assert!(stage != "final" || !name.contains(".tmp"), "temporary file left: {}", p.display());
                if p.is_dir() {
                    dirs.push(p);
                } else if name == "model.safetensors" || (name.ends_with(".safetensors") && !name.starts_with("patch_adam")) {
                    ovexp::model::checkpoint::load(&p, &cfg.model, &burn::tensor::Device::flex()).unwrap_or_else(|e| panic!("{stage}: {e}"));
                }
            }
        }
    };
    // aborted right before the first resume state is committed, then before a `last` checkpoint
    for (i, name) in ["state.json", "last.safetensors"].iter().enumerate() {
        let st = fit(out.path(), i > 0).env("OVEXP_FAULT_ABORT_BEFORE_RENAME", name).status().unwrap();
        assert!(!st.success(), "the fault before renaming {name} did not fire");
        all_checkpoints_load(name);
    }
    // SIGKILL at seeded random moments
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut landed = 0;
    for _ in 0..4 {
        let mut child = fit(out.path(), true).spawn().unwrap();
        std::thread::sleep(std::time::Duration::from_millis(rng.random_range(300..2500)));
        let _ = child.kill();
        landed += (!child.wait().unwrap().success()) as usize;
        all_checkpoints_load("after SIGKILL");
    }
    assert!(landed >= 1, "no SIGKILL landed during a run; the runs are too fast for this test");
    assert!(fit(out.path(), true).status().unwrap().success());
    all_checkpoints_load("final");
    let a = std::fs::read(full.path().join("last.safetensors")).unwrap();
    let b = std::fs::read(out.path().join("last.safetensors")).unwrap();
    assert!(a == b, "weights after kills and resumes differ from the uninterrupted run");
    assert_eq!(std::fs::read_to_string(out.path().join("metrics.jsonl")).unwrap().lines().count(), 3);
}

#[test]
fn a_second_fit_into_the_same_folder_is_refused_with_the_holders_pid() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let out = tempfile::tempdir().unwrap();
    let _lock = ovexp::io::DirLock::acquire(out.path()).unwrap();
    let e = ovexp::train::fit(
        &FitJob { config: tiny_config(data.path()), out: out.path().to_path_buf(), max_steps: Some(1), progress: false, resume: false, overwrite: false, device: "flex".into() },
        Vocabulary::embedded(),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains(&std::process::id().to_string()) && e.contains("in use"), "{e}");
}

/// A run trained with paths relative to its working folder records them absolute, so its
/// checkpoints load (dataset and table found) from any other folder.
#[test]
fn a_run_trained_with_relative_paths_is_found_from_another_folder() {
    let root = tempfile::tempdir().unwrap();
    tiny_dataset(&root.path().join("data"));
    std::fs::copy(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors"), root.path().join("table.safetensors")).unwrap();
    let mut cfg = tiny_config(Path::new("data"));
    cfg.data.table = PathBuf::from("table.safetensors");
    std::fs::write(root.path().join("tiny.toml"), toml::to_string(&cfg).unwrap()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-train")).args(["fit", "tiny.toml", "--out", "run", "--max-steps", "1"]).current_dir(root.path()).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(root.path().join("run/config.json")).unwrap()).unwrap();
    let dir = PathBuf::from(meta["train"]["data"]["dir"].as_str().unwrap());
    assert!(dir.is_absolute() && dir == root.path().join("data").canonicalize().unwrap(), "{dir:?}");
    // this test's working folder is the crate root, not `root`
    let p = ovexp::eval::policy::Predictor::load(&root.path().join("run/last.safetensors")).unwrap();
    assert_eq!(p.data_dir.as_deref(), Some(dir.as_path()));
}

#[test]
fn a_dataset_of_another_vocabulary_is_refused_naming_both_hashes() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    // The embedded vocabulary with another background name: another category hash.
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/datasets/vocab/hm3dsem-ovexp92.json")).unwrap();
    let changed = text.replacen("\"other\": \"other\"", "\"other\": \"misc\"", 1);
    assert_ne!(changed, text);
    let file = data.path().join("misc.json");
    std::fs::write(&file, changed).unwrap();
    let misc = Vocabulary::load(&file).unwrap();
    assert_ne!(misc.hash(), Vocabulary::embedded().hash());
    let out = tempfile::tempdir().unwrap();
    let job =
        FitJob { config: tiny_config(data.path()), out: out.path().to_path_buf(), max_steps: Some(1), progress: false, resume: false, overwrite: false, device: "flex".into() };
    let e = ovexp::train::fit(&job, &misc).unwrap_err().to_string();
    assert!(e.contains("manifest.json") && e.contains(misc.hash()) && e.contains(Vocabulary::embedded().hash()) && e.contains("--vocab"), "{e}");
    assert!(!out.path().join("config.json").exists(), "nothing is written");
    // The CLI takes --vocab and fails the same way, exit code 1.
    let cfg = out.path().join("fit.toml");
    std::fs::write(&cfg, toml::to_string(&tiny_config(data.path())).unwrap()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-train"))
        .arg("fit")
        .arg(&cfg)
        .arg("--out")
        .arg(out.path().join("run"))
        .arg("--max-steps")
        .arg("1")
        .arg("--vocab")
        .arg(&file)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains(misc.hash()));
}

/// `data.target_room`: `validate` loads every scene's floor regions, and the samples `fit`
/// trains on gain target cells (the goal's room) without losing any: each sample's target is at
/// least the plain one everywhere, larger somewhere in some sample, and its goal is the same.
#[test]
fn a_room_target_adds_the_goals_room_to_the_samples_fit_trains_on() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let ds = ovexp::store::Dataset::open(data.path()).unwrap();
    let plain = tiny_config(data.path());
    let mut room = plain.clone();
    room.data.target_room = 0.5;
    let table = ovexp::embed::EmbeddingTable::load(&plain.data.table).unwrap();
    let setup_plain = ovexp::train::validate(&plain, &ds, &table, Vocabulary::embedded()).unwrap();
    let setup_room = ovexp::train::validate(&room, &ds, &table, Vocabulary::embedded()).unwrap();
    assert!(setup_plain.rooms.is_empty());
    assert_eq!(setup_room.rooms.len(), ds.manifest.scenes.len(), "every scene's regions");
    let train = ovexp::train::training_samples(&plain, &ds).unwrap();
    let (mut gained, mut samples) = (0, 0);
    for batch in ovexp::train::epoch_batches(&plain, &train, 0).iter().take(3) {
        let a = ovexp::train::export::prepare_batch(&ds, batch, &plain, &setup_plain).unwrap();
        let b = ovexp::train::export::prepare_batch(&ds, batch, &room, &setup_room).unwrap();
        assert_eq!(a.len(), b.len());
        for (a, b) in a.iter().zip(&b) {
            assert_eq!(a.goal, b.goal);
            assert_eq!(a.target.len(), b.target.len());
            assert!(a.target.iter().zip(&b.target).all(|(x, y)| y >= x));
            gained += b.target.iter().zip(&a.target).any(|(y, x)| y > x) as usize;
            samples += 1;
        }
    }
    assert!(gained > 0, "no sample of {samples} gained a room target");
}

/// The room head's scores on `samples`, scored as `fit`'s validation scores it (centre crops, at
/// the head's grid: the centre pixel of each `k × k` block, labelled pixels only, unexplored
/// ones only if `unexplored_only`): (accuracy, the most common type's share of the same pixels —
/// the accuracy of naming it everywhere —, their count).
fn room_scores(
    model: &ovexp::model::GoalPredictor,
    cfg: &TrainConfig,
    ds: &ovexp::store::Dataset,
    setup: &ovexp::train::data::SampleSetup,
    samples: &[ovexp::store::SampleRef],
    unexplored_only: bool,
) -> (f64, f64, usize) {
    use burn::tensor::{Tensor, TensorData};
    let table = ovexp::embed::EmbeddingTable::load(&cfg.data.table).unwrap();
    let names = &ds.manifest.vocab.categories;
    let classes = ovexp::embed::langmap::class_table(&table, names, &ds.manifest.vocab.other).unwrap();
    let (c, k, e) = (cfg.model.crop, cfg.model.up_strides[1], cfg.model.embed_dim);
    let side = c / k;
    let device = burn::tensor::Device::flex();
    let table_t = Tensor::<2>::from_data(TensorData::new(classes, [names.len() + 1, e]), &device);
    let (vcfg, batches) = ovexp::train::validation_batches(cfg, samples);
    let (mut right, mut by_type) = (0usize, vec![0usize; ovexp::model::ROOM_TYPES.len() + 1]);
    for batch in &batches {
        let prepared = ovexp::train::export::prepare_batch(ds, batch, &vcfg, setup).unwrap();
        let n = prepared.len();
        let (mut planes, mut goals, mut sparse) = (Vec::new(), Vec::new(), ovexp::model::SparseClasses::default());
        for (b, p) in prepared.iter().enumerate() {
            planes.extend_from_slice(&p.planes);
            for &(px, class, v) in &p.entries {
                sparse.push(b, px as usize, class as usize, v, c, cfg.model.patch);
            }
            goals.extend_from_slice(table.get(&names[p.goal as usize]).unwrap());
        }
        let x = Tensor::<4>::from_data(TensorData::new(planes, [n, 2, c, c]), &device);
        let g = Tensor::<2>::from_data(TensorData::new(goals, [n, e]), &device);
        let (_, rooms) = model.forward_sparse_heads(x, &sparse, g, table_t.clone());
        let best: Vec<i64> = rooms.expect("room logits").argmax(1).into_data().convert::<i64>().try_to_vec::<i64>().unwrap();
        assert_eq!(best.len(), n * side * side);
        for (b, p) in prepared.iter().enumerate() {
            assert_eq!(p.rooms.len(), c * c, "every house here has a layout");
            for (cell, &guess) in best[b * side * side..(b + 1) * side * side].iter().enumerate() {
                let px = ((cell / side) * k + k / 2) * c + (cell % side) * k + k / 2;
                let (label, explored) = (p.rooms[px] as usize, p.planes[c * c + px]);
                if label > 0 && (explored == 0.0 || !unexplored_only) {
                    by_type[label] += 1;
                    right += (guess + 1 == label as i64) as usize;
                }
            }
        }
    }
    let labelled: usize = by_type.iter().sum();
    assert!(labelled > 0, "no labelled pixel in {} samples", samples.len());
    (right as f64 / labelled as f64, *by_type.iter().max().unwrap() as f64 / labelled as f64, labelled)
}

/// `model.room_head`: `validate` reads every procedural house's room types, the samples `fit`
/// trains on carry a room-type label on the house's floor (types of `ROOM_TYPES`, the house's
/// own), the reported loss is the goal's BCE alone (the first step's equals the headless
/// model's: same weights, same batch), validation reports the head's accuracy on unexplored
/// pixels and the majority type's share (the same numbers as scoring the checkpoint here), the
/// head learns the training houses' room types well above naming the most common type
/// everywhere, and the checkpoint loads with its head.
#[test]
fn a_room_head_learns_the_layouts_room_types_beside_the_goal() {
    let data = tempfile::tempdir().unwrap();
    crate::util::tiny_dataset(data.path(), 5);
    let ds = ovexp::store::Dataset::open(data.path()).unwrap();
    let plain = tiny_config(data.path());
    let mut head = plain.clone();
    head.model.room_head = true;
    let table = ovexp::embed::EmbeddingTable::load(&plain.data.table).unwrap();
    let setup = ovexp::train::validate(&head, &ds, &table, Vocabulary::embedded()).unwrap();
    assert_eq!(setup.room_types.len(), ds.manifest.scenes.len(), "every house's layout");
    let train = ovexp::train::training_samples(&head, &ds).unwrap();
    let batch = &ovexp::train::epoch_batches(&head, &train, 0)[0];
    for p in ovexp::train::export::prepare_batch(&ds, batch, &head, &setup).unwrap() {
        assert_eq!(p.rooms.len(), head.model.crop * head.model.crop);
        assert!(p.rooms.iter().all(|&l| l as usize <= ovexp::model::ROOM_TYPES.len()));
        assert!(p.rooms.iter().filter(|&&l| l > 0).count() > p.rooms.len() / 10, "the crop holds floor");
    }
    let fit = |cfg: &TrainConfig, steps: usize| {
        let out = tempfile::tempdir().unwrap();
        let job = FitJob { config: cfg.clone(), out: out.path().to_path_buf(), max_steps: Some(steps), progress: false, resume: false, overwrite: false, device: "flex".into() };
        (ovexp::train::fit(&job, Vocabulary::embedded()).unwrap(), out)
    };
    let (a, _) = fit(&plain, 1);
    let (b, _) = fit(&head, 1);
    assert_eq!(a.first_loss, b.first_loss, "the reported loss is the goal's BCE");
    // Learning the types, on the training pixels. This tiny model's head sits at or below naming
    // the majority type everywhere for its first ~100–200 steps (with the default room_loss 0.1
    // and lr 5e-3 cosine still after 300: 0.439 vs 0.437), then leaves that plateau at a step that
    // depends on the seed; a constant lr of 3e-3 with room_loss 3 leaves it earliest. 300 steps of
    // that: 0.621 vs 0.437 with this seed, 0.553 / 0.607 / 0.604 with seeds 1 / 2 / 3 (200 steps
    // were not enough for seed 2: 0.450), so a margin of 0.05 has headroom; a head that learnt
    // nothing fails it (the majority type everywhere scores the majority share; room_loss 0:
    // 0.116).
    let mut learn = head.clone();
    (learn.optim.room_loss, learn.optim.lr, learn.optim.min_lr, learn.optim.epochs) = (3.0, 3e-3, 3e-3, 50);
    let steps = 300;
    let (r, out) = fit(&learn, steps);
    assert_eq!(r.steps, steps);
    let metrics = std::fs::read_to_string(out.path().join("metrics.jsonl")).unwrap();
    let last: serde_json::Value = serde_json::from_str(metrics.lines().last().unwrap()).unwrap();
    assert_eq!(last["step"], steps, "the last validation scores the last checkpoint");
    let acc = last["val_room_accuracy"].as_f64().unwrap_or_else(|| panic!("no room accuracy in {metrics}"));
    let majority = last["val_room_majority"].as_f64().unwrap_or_else(|| panic!("no room majority in {metrics}"));
    let device = burn::tensor::Device::flex();
    let m = ovexp::model::checkpoint::load(&out.path().join("last.safetensors"), &learn.model, &device).unwrap();
    assert!(m.decoder.rooms.is_some());
    // validation's numbers are the checkpoint's (its host kernels against burn's path here: an
    // argmax near a tie may differ)
    let (val_acc, val_majority, val_n) = room_scores(&m, &learn, &ds, &setup, &ds.samples(Some("val")), true);
    assert!(
        (acc - val_acc).abs() <= 0.01 && (majority - val_majority).abs() < 1e-9,
        "reported accuracy {acc} / majority {majority}, scored {val_acc} / {val_majority} on {val_n} pixels"
    );
    let (train_acc, train_majority, train_n) = room_scores(&m, &learn, &ds, &setup, &train, false);
    eprintln!("room head after {steps} steps: training pixels {train_acc:.3} (majority {train_majority:.3}, {train_n} pixels), held-out house {acc:.3} (majority {majority:.3})");
    assert!(
        train_acc >= train_majority + 0.05,
        "room head accuracy on its {train_n} training pixels {train_acc:.3}, naming the most common type {train_majority:.3}: it learnt nothing"
    );
    let e = ovexp::model::checkpoint::load(&out.path().join("last.safetensors"), &plain.model, &device).map(|_| ());
    assert!(e.is_ok(), "a headless config reads the goal path of a checkpoint with a head");
}

/// A second `fit` into a folder that holds a run is refused and leaves the first run's files
/// byte-identical; `--overwrite` replaces the run (its old checkpoints gone, other files kept);
/// `--resume` with `--overwrite` is refused. The run's `config.json` records the scenes it
/// trained on and the generation config of its maps.
#[test]
fn a_second_fit_into_a_run_folder_is_refused_unless_resumed_or_overwritten() {
    let data = tempfile::tempdir().unwrap();
    tiny_dataset(data.path());
    let out = tempfile::tempdir().unwrap();
    let job = |max_steps: usize, overwrite: bool, resume: bool| FitJob {
        config: tiny_config(data.path()),
        out: out.path().to_path_buf(),
        max_steps: Some(max_steps),
        progress: false,
        resume,
        overwrite,
        device: "flex".into(),
    };
    ovexp::train::fit(&job(2, false, false), Vocabulary::embedded()).unwrap();
    // a stale checkpoint of an older, longer run, and a file of the user's
    std::fs::copy(out.path().join("epoch-000.safetensors"), out.path().join("epoch-007.safetensors")).unwrap();
    std::fs::write(out.path().join("notes.txt"), "mine").unwrap();
    let snapshot = |dir: &Path| {
        let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
            .unwrap()
            .flatten()
            .filter(|e| e.path().is_file() && !e.file_name().to_string_lossy().starts_with('.'))
            .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
            .collect();
        v.sort();
        v
    };
    let before = snapshot(out.path());
    let e = ovexp::train::fit(&job(1, false, false), Vocabulary::embedded()).unwrap_err().to_string();
    assert!(e.contains(&out.path().display().to_string()) && e.contains("already holds a run") && e.contains("epoch-007.safetensors") && e.contains("--overwrite"), "{e}");
    assert!(before == snapshot(out.path()), "the refused run changed the folder");
    let e = ovexp::train::fit(&job(1, true, true), Vocabulary::embedded()).unwrap_err().to_string();
    assert!(e.contains("--resume") && e.contains("--overwrite"), "{e}");
    // --overwrite: the old run's entries go, the user's file stays
    ovexp::train::fit(&job(1, true, false), Vocabulary::embedded()).unwrap();
    assert!(!out.path().join("epoch-007.safetensors").exists(), "the old run's checkpoint is still there");
    assert_eq!(std::fs::read_to_string(out.path().join("notes.txt")).unwrap(), "mine");
    assert_eq!(ovexp::train::run_entries(out.path()).unwrap().iter().filter(|n| n.starts_with("epoch-")).count(), 1);
    let meta: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.path().join("config.json")).unwrap()).unwrap();
    let ds = ovexp::store::Dataset::open(data.path()).unwrap();
    let train: Vec<&str> = ds.manifest.scenes.iter().filter(|s| s.split == "train").map(|s| s.id.as_str()).collect();
    let recorded: Vec<&str> = meta["train_scenes"].as_array().unwrap().iter().map(|v| v.as_str().unwrap()).collect();
    assert!(!recorded.is_empty() && recorded.iter().all(|s| train.contains(s)), "{recorded:?} vs {train:?}");
    assert_eq!(meta["data_generation"], ds.manifest.config);
    // stopped inside its first epoch, the run has checkpoints but no resume state: --resume
    // with another config is refused (its checkpoints would stay beside the new run's), with
    // the same config it starts again from the beginning
    assert!(!out.path().join("resume/state.json").exists(), "this test needs a run without a resume state");
    let mut other = job(1, false, true);
    other.config.optim.lr *= 2.0;
    let e = ovexp::train::fit(&other, Vocabulary::embedded()).unwrap_err().to_string();
    assert!(e.contains("nothing to resume") && e.contains("--overwrite"), "{e}");
    ovexp::train::fit(&job(1, false, true), Vocabulary::embedded()).unwrap();
}
