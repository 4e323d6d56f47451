//! Training-step benchmark (forward + BCE + backward + AdamW), batch 8, on real samples of a
//! dataset (`OVEXP_BENCH_DATA`, default `datasets/synth/maps` from the quick start): the sparse
//! fast path and the dense `(C + 2)`-channel language-map path, paper architecture (D = 512,
//! width 64, 2 layers), crops 240 and 720, C = 384 and 512. Prints samples/s per figure.
//! Compare with `../shared/bench/torch_ref.py` (2 threads, oneDNN off) run in the same sitting.
//! Run: `cargo bench --bench train [-- --quick]`.

use std::time::Instant;

use burn::optim::{AdamWConfig, GradientsParams};
use burn::tensor::{Device, Distribution, Tensor, TensorData};
use ovexp::model::{ModelConfig, SparseClasses};
use ovexp::store::Dataset;
use ovexp::train::bce_with_logits;
use ovexp::train::data::{AugmentConfig, TargetKind, prepare};
use rand::SeedableRng;

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let root = std::env::var("OVEXP_BENCH_DATA").unwrap_or_else(|_| "datasets/synth/maps".into());
    let ds = match Dataset::open(std::path::Path::new(&root)) {
        Ok(d) => d,
        Err(e) => {
            eprintln!("bench train: {e}; run ./scripts/quickstart.sh first or set OVEXP_BENCH_DATA");
            return;
        }
    };
    let samples = ds.samples(Some("train"));
    let b = 8usize;
    let threads = rayon::current_num_threads();
    let crops: &[usize] = if quick { &[240] } else { &[240, 720] };
    for &crop in crops {
        for &c_dim in &[384usize, 512] {
            let cfg = ModelConfig { embed_dim: c_dim, crop, ..ModelConfig::default() };
            let k = ds.manifest.vocab.categories.len() + 1;
            let device = Device::flex().autodiff();
            let mut model = cfg.init(&device);
            let mut optim = AdamWConfig::new().with_weight_decay(1e-4).with_epsilon(1e-8).init();
            let table = Tensor::<2>::random([k, c_dim], Distribution::Normal(0.0, 0.05), &device);
            let goal = Tensor::<2>::random([b, c_dim], Distribution::Normal(0.0, 0.05), &device);
            let mut planes = Vec::new();
            let mut sparse = SparseClasses::default();
            let mut targets = Vec::new();
            for i in 0..b {
                let s = samples[(i * 37) % samples.len()];
                let maps = ds.read_episode(s.episode).unwrap();
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(i as u64);
                let p = prepare(&maps, s, crop, TargetKind::Final, &vec![false; k - 1], &AugmentConfig::default(), &mut rng);
                planes.extend_from_slice(&p.planes);
                for &(px, cl, v) in &p.entries {
                    sparse.push(i, px as usize, cl as usize, v, crop, cfg.patch);
                }
                targets.extend_from_slice(&p.target);
            }
            let y = Tensor::<4>::from_data(TensorData::new(targets, [b, 1, crop, crop]), &device);
            let x2 = Tensor::<4>::from_data(TensorData::new(planes, [b, 2, crop, crop]), &device);
            let reps = if quick { 2 } else { 3 };
            let mut times = Vec::new();
            for r in 0..reps + 1 {
                let t = Instant::now();
                let loss = bce_with_logits(model.forward_sparse(x2.clone(), &sparse, goal.clone(), table.clone()), y.clone(), None);
                let grads = GradientsParams::from_grads(loss.backward(), &model);
                model = optim.step(1e-4, model, grads);
                if r > 0 {
                    times.push(t.elapsed().as_secs_f64());
                }
            }
            let med = { times.sort_by(f64::total_cmp); times[times.len() / 2] };
            println!(
                "{{\"name\":\"train.step_sparse\",\"config\":{{\"crop\":{crop},\"batch\":{b},\"C\":{c_dim},\"entries\":{}}},\"median\":{:.3},\"min\":{:.3},\"max\":{:.3},\"unit\":\"samples/s\",\"threads\":{threads},\"backend\":\"flex\"}}",
                sparse.len(),
                b as f64 / med,
                b as f64 / times.last().unwrap(),
                b as f64 / times[0]
            );
            if crop <= 240 {
                // the dense (C + 2)-channel language-map path, for comparison
                let x = Tensor::<4>::random([b, c_dim + 2, crop, crop], Distribution::Default, &device);
                let mut dense = Vec::new();
                for r in 0..reps + 1 {
                    let t = Instant::now();
                    let loss = bce_with_logits(model.forward(x.clone(), goal.clone()), y.clone(), None);
                    let grads = GradientsParams::from_grads(loss.backward(), &model);
                    model = optim.step(1e-4, model, grads);
                    if r > 0 {
                        dense.push(t.elapsed().as_secs_f64());
                    }
                }
                dense.sort_by(f64::total_cmp);
                println!(
                    "{{\"name\":\"train.step_dense_language_map\",\"config\":{{\"crop\":{crop},\"batch\":{b},\"C\":{c_dim}}},\"median\":{:.3},\"min\":{:.3},\"max\":{:.3},\"unit\":\"samples/s\",\"threads\":{threads},\"backend\":\"flex\"}}",
                    b as f64 / dense[dense.len() / 2],
                    b as f64 / dense.last().unwrap(),
                    b as f64 / dense[0]
                );
            }
        }
    }
}
