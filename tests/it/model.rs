//! The burn goal predictor against the PyTorch reference (`tests/reference/ovexp_model.py`,
//! fixture by `tests/reference/gen_golden.py`): same logits to 1e-4 from the same checkpoint,
//! folded path included; checkpoint round trip; output shapes for P = 16/24/36.

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use ovexp::model::{ModelConfig, checkpoint};

fn golden() -> std::path::PathBuf {
    fixture("golden")
}

/// `golden` (the paper's model) or `golden_affinity` (with `model.affinity_channels`).
fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

const FIXTURES: [&str; 2] = ["golden", "golden_affinity"];

fn io_tensor<const D: usize>(name: &str, device: &Device) -> (Tensor<D>, Vec<f32>) {
    fixture_tensor("golden", name, device)
}

fn fixture_tensor<const D: usize>(dir: &str, name: &str, device: &Device) -> (Tensor<D>, Vec<f32>) {
    let bytes = std::fs::read(fixture(dir).join("io.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let t = st.tensor(name).unwrap();
    let v: Vec<f32> = t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    let shape: [usize; D] = t.shape().try_into().unwrap();
    (Tensor::<D>::from_data(TensorData::new(v.clone(), shape), device), v)
}

fn max_diff(a: Tensor<4>, b: &[f32]) -> f32 {
    max_abs_diff(&a.into_data().try_to_vec::<f32>().unwrap(), b)
}

/// `max |a − b|`, NaN where any difference is NaN (`f32::max` would drop it, and a NaN output
/// would pass every `d < tol`); the lengths must match (`zip` would compare a prefix).
fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "compared slices differ in length");
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, |m, d| if d > m || d.is_nan() { d } else { m })
}

fn load_fixture(dir: &str, device: &Device) -> (ModelConfig, ovexp::model::GoalPredictor) {
    let cfg: ModelConfig = serde_json::from_str(&std::fs::read_to_string(fixture(dir).join("config.json")).unwrap()).unwrap();
    let model = checkpoint::load(&fixture(dir).join("model.safetensors"), &cfg, device).unwrap();
    (cfg, model)
}

#[test]
fn burn_model_matches_the_pytorch_reference() {
    let device = Device::flex();
    for dir in FIXTURES {
        let (_, model) = load_fixture(dir, &device);
        assert_eq!(model.affinity.is_some(), dir == "golden_affinity");
        let (x, _) = fixture_tensor::<4>(dir, "x", &device);
        let (g, _) = fixture_tensor::<2>(dir, "g", &device);
        let (_, expected) = fixture_tensor::<4>(dir, "logits", &device);
        let d = max_diff(model.forward(x, g.clone()), &expected);
        assert!(d < 1e-4, "{dir}: max |Δ| = {d}");
        let (s, _) = fixture_tensor::<4>(dir, "s", &device);
        let (table, _) = fixture_tensor::<2>(dir, "table", &device);
        let (_, expected) = fixture_tensor::<4>(dir, "logits_folded", &device);
        let d = max_diff(model.forward_folded(s, g, table), &expected);
        assert!(d < 1e-4, "{dir} folded: max |Δ| = {d}");
    }
}

#[test]
fn goal_affinity_on_class_weights_equals_it_on_the_language_map() {
    // The affinity scores are linear in the cell feature, so the per-class path (class weights
    // S and the table E) gives what the dense path gives on the language map S·E.
    let device = Device::flex();
    let (_, model) = load_fixture("golden_affinity", &device);
    let (s, sv) = fixture_tensor::<4>("golden_affinity", "s", &device); // [2, 7, 32, 32]
    let (g, _) = fixture_tensor::<2>("golden_affinity", "g", &device);
    let (table, tv) = fixture_tensor::<2>("golden_affinity", "table", &device); // [5, 8]
    let plane = 32 * 32;
    let mut lang = vec![0f32; 2 * 10 * plane];
    for b in 0..2 {
        lang[b * 10 * plane..(b * 10 + 2) * plane].copy_from_slice(&sv[b * 7 * plane..(b * 7 + 2) * plane]);
        for k in 0..5 {
            for c in 0..8 {
                for px in 0..plane {
                    lang[(b * 10 + 2 + c) * plane + px] += sv[(b * 7 + 2 + k) * plane + px] * tv[k * 8 + c];
                }
            }
        }
    }
    let a = model.affinity.as_ref().unwrap();
    let via_classes = a.from_weights(s, g.clone(), table, 8).into_data().try_to_vec::<f32>().unwrap();
    let via_map = a.from_map(Tensor::<4>::from_data(TensorData::new(lang, [2, 10, 32, 32]), &device), g, 8).into_data().try_to_vec::<f32>().unwrap();
    let d = max_abs_diff(&via_classes, &via_map);
    assert!(d < 1e-3, "max |Δ| = {d}");
    assert!(via_classes.iter().any(|&v| v.abs() > 0.1), "the affinity tokens are not all ~0");
}

#[test]
fn checkpoint_round_trip_keeps_every_weight_and_names_bad_files() {
    let device = Device::flex();
    let cfg: ModelConfig = serde_json::from_str(&std::fs::read_to_string(golden().join("config.json")).unwrap()).unwrap();
    let model = checkpoint::load(&golden().join("model.safetensors"), &cfg, &device).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.safetensors");
    checkpoint::save(&model, &p).unwrap();
    let again = checkpoint::load(&p, &cfg, &device).unwrap();
    assert_eq!(checkpoint::state_dict(&model), checkpoint::state_dict(&again));
    let original = std::fs::read(golden().join("model.safetensors")).unwrap();
    let names = |b: &[u8]| {
        let mut v: Vec<String> = safetensors::SafeTensors::deserialize(b).unwrap().names().into_iter().map(String::from).collect();
        v.sort();
        v
    };
    assert_eq!(names(&original), names(&std::fs::read(&p).unwrap()), "same PyTorch names as the reference state_dict");
    // truncated file, wrong config
    std::fs::write(&p, &original[..original.len() / 2]).unwrap();
    let e = checkpoint::load(&p, &cfg, &device).unwrap_err().to_string();
    assert!(e.contains("m.safetensors"), "{e}");
    let mut other = cfg.clone();
    other.hidden = 16;
    let e = checkpoint::load(&golden().join("model.safetensors"), &other, &device).unwrap_err().to_string();
    assert!(e.contains("film.h.weight") || e.contains("shape"), "{e}");
}

#[test]
fn output_shapes_for_patch_16_24_36() {
    let device = Device::flex();
    for p in [16usize, 24, 36] {
        let cfg = ModelConfig { embed_dim: 6, patch_dim: 32, hidden: 16, heads: 4, feed_forward: 32, crop: 2 * 72, ..ModelConfig::default() }.with_patch(p);
        cfg.validate().unwrap();
        let m = cfg.init(&device);
        let x = Tensor::<4>::zeros([2, 8, cfg.crop, cfg.crop], &device);
        let g = Tensor::<2>::zeros([2, 6], &device);
        assert_eq!(m.forward(x, g).dims(), [2, 1, cfg.crop, cfg.crop], "P = {p}");
    }
    let bad = ModelConfig { crop: 100, ..ModelConfig::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("multiple"));
}

#[test]
fn sparse_fast_path_equals_the_folded_dense_path() {
    for dir in FIXTURES {
        sparse_equals_folded(dir);
    }
}

fn sparse_equals_folded(dir: &str) {
    use ovexp::model::SparseClasses;
    let device = Device::flex();
    let (_, model) = load_fixture(dir, &device);
    let (s, sv) = fixture_tensor::<4>(dir, "s", &device); // [2, 7, 32, 32]
    let (g, _) = fixture_tensor::<2>(dir, "g", &device);
    let (table, _) = fixture_tensor::<2>(dir, "table", &device);
    let dense = model.forward_folded(s, g.clone(), table.clone());
    // the same class weights, sparsified (keep every value, most are non-zero here)
    let (m, p) = (32usize, 8usize);
    let plane = m * m;
    let mut planes = Vec::new();
    let mut sparse = SparseClasses::default();
    for b in 0..2 {
        let base = b * 7 * plane;
        planes.extend_from_slice(&sv[base..base + 2 * plane]);
        for k in 0..5 {
            for px in 0..plane {
                let v = sv[base + (2 + k) * plane + px];
                if v != 0.0 {
                    sparse.push(b, px, k, v, m, p);
                }
            }
        }
    }
    let planes = Tensor::<4>::from_data(TensorData::new(planes, [2, 2, m, m]), &device);
    let fast = model.forward_sparse(planes, &sparse, g, table);
    let a: Vec<f32> = dense.into_data().try_to_vec::<f32>().unwrap();
    let d = max_diff(fast, &a);
    assert!(d < 1e-4, "{dir}: max |Δ| = {d}");
}

/// A batch of 2 with uniform patches (whole patches of one class or explored, weight 1) and
/// mixed ones (several classes per cell, fractional weights): planes `[2, 2, 32, 32]`, entries.
fn kernel_batch(seed: u64, classes: usize) -> (Vec<f32>, ovexp::model::SparseClasses) {
    use rand::{RngExt, SeedableRng};
    let (m, p) = (32usize, 8usize);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut planes = vec![0f32; 2 * 2 * m * m];
    let mut sparse = ovexp::model::SparseClasses::default();
    for b in 0..2 {
        for px in 0..m * m {
            let (r, c) = (px / m, px % m);
            let patch = (r / p) * (m / p) + c / p;
            if patch % 3 == 0 {
                planes[(b * 2 + 1) * m * m + px] = 1.0; // explored, uniform over the patch
                sparse.push(b, px, patch % classes, 1.0, m, p); // one class, uniform
            } else {
                if rng.random_bool(0.3) {
                    planes[(b * 2) * m * m + px] = rng.random_range(0.2..1.0);
                }
                planes[(b * 2 + 1) * m * m + px] = rng.random_range(0.0..1.0);
                let k1 = rng.random_range(0..classes);
                let w = rng.random_range(0.1..1.0f32);
                sparse.push(b, px, k1, w, m, p);
                if rng.random_bool(0.5) {
                    sparse.push(b, px, (k1 + 1) % classes, 1.0 - w, m, p);
                }
            }
        }
    }
    (planes, sparse)
}

#[test]
fn patch_kernel_forward_equals_the_sparse_path_and_the_prefolded_inference_path() {
    for dir in FIXTURES {
        kernel_equals_sparse(dir);
    }
}

fn kernel_equals_sparse(dir: &str) {
    use ovexp::model::patch_kernel::{PatchKernel, PatchPlan};
    let device = Device::flex();
    let (cfg, model) = load_fixture(dir, &device);
    let (_, gv) = fixture_tensor::<2>(dir, "g", &device);
    let (_, tv) = fixture_tensor::<2>(dir, "table", &device); // [5, 8]
    let (planes, sparse) = kernel_batch(3, 5);
    let plan = PatchPlan::new(&planes, &sparse, 2, 32, 8);
    let (rows, uniform) = plan.counts();
    assert!(uniform > 0 && rows > 0, "both kernel branches run ({rows} rows, {uniform} uniform patches)");
    let mut kernel = PatchKernel::new(model.patch_weight_host(), cfg.embed_dim + 2, 64, cfg.patch_dim);
    let mut tokens = Vec::new();
    kernel.forward(&plan, &tv, &mut tokens);
    // the inference path folds the whole table once: the same tokens
    let mut prefolded = Vec::new();
    kernel.forward_prefolded(&plan, &kernel.fold_all(&tv), &mut prefolded, &mut Default::default());
    let fold_diff = max_abs_diff(&tokens, &prefolded);
    assert!(fold_diff < 1e-5, "prefolded tokens differ by {fold_diff}");
    let g = Tensor::<2>::from_data(TensorData::new(gv.clone(), [2, 8]), &device);
    let t = Tensor::<3>::from_data(TensorData::new(tokens, [2, 16, cfg.patch_dim]), &device);
    let table = Tensor::<2>::from_data(TensorData::new(tv, [5, 8]), &device);
    let planes = Tensor::<4>::from_data(TensorData::new(planes, [2, 2, 32, 32]), &device);
    let affinity = model.affinity_tokens(planes.clone(), &sparse, g.clone(), table.clone());
    let fast = model.forward_tokens(t, g.clone(), affinity);
    let reference = model.forward_sparse(planes, &sparse, g, table);
    let d = max_diff(fast, &reference.into_data().try_to_vec::<f32>().unwrap());
    assert!(d < 1e-4, "{dir}: max |Δ| = {d}");
}

#[test]
fn host_training_steps_equal_burn_autodiff_and_adamw() {
    host_steps_equal_autodiff(0, false);
}

#[test]
fn host_training_steps_with_goal_affinity_equal_burn_autodiff_and_adamw() {
    host_steps_equal_autodiff(3, false);
}

/// With the room head and its cross-entropy in the objective (as `fit` trains it): its
/// gradient reaches the shared layers through the host segments as through autodiff.
#[test]
fn host_training_steps_with_the_room_head_equal_burn_autodiff_and_adamw() {
    host_steps_equal_autodiff(0, true);
}

fn host_steps_equal_autodiff(affinity_channels: usize, room_head: bool) {
    use burn::optim::{AdamWConfig, GradientsParams};
    use ovexp::model::patch_kernel::{AdamW, PatchKernel, PatchPlan};
    use ovexp::train::bce_with_logits;
    let device = Device::flex().autodiff();
    let cfg = ModelConfig {
        embed_dim: 8,
        patch: 8,
        patch_dim: 16,
        hidden: 8,
        heads: 2,
        feed_forward: 16,
        dropout: 0.0,
        crop: 32,
        affinity_channels,
        affinity_rank: 2,
        room_head,
        ..ModelConfig::default()
    }
    .with_patch(8);
    // room-type labels at the head's grid (0 = none), one-hot as `fit` builds them, weighted
    // well above `optim.room_loss`'s default so that a lost gradient shows
    let (types, side) = (ovexp::model::ROOM_TYPES.len(), 32 / cfg.up_strides[1]);
    let labels: Vec<usize> = (0..2 * side * side).map(|i| (i * 7 + i / 5) % (types + 1)).collect();
    let mut onehot = vec![0f32; 2 * types * side * side];
    for (i, &l) in labels.iter().enumerate().filter(|(_, l)| **l > 0) {
        onehot[((i / (side * side)) * types + l - 1) * side * side + i % (side * side)] = 1.0;
    }
    let room_count = labels.iter().filter(|&&l| l > 0).count();
    let room_targets = Tensor::<4>::from_data(TensorData::new(onehot, [2, types, side, side]), &device);
    let objective = |logits: Tensor<4>, rooms: Option<Tensor<4>>, y: Tensor<4>| {
        let bce = bce_with_logits(logits, y, None);
        assert_eq!(rooms.is_some(), room_head, "room logits exactly with a room head");
        match rooms {
            Some(r) => (bce.clone() + ovexp::train::room_cross_entropy(r, room_targets.clone(), room_count) * 2.0, bce),
            None => (bce.clone(), bce),
        }
    };
    let init = cfg.init_seeded(11, &device);
    let table_v: Vec<f32> = (0..5 * 8).map(|i| ((i * 37 % 11) as f32 - 5.0) / 10.0).collect();
    let table = Tensor::<2>::from_data(TensorData::new(table_v.clone(), [5, 8]), &device);
    // goals near class embeddings (a goal in view), so that the affinity channels fire: on
    // unrelated goals every channel stays below its threshold and gets no gradient
    let goal_v: Vec<f32> = if affinity_channels > 0 { [&table_v[0..8], &table_v[16..24]].concat() } else { (0..16).map(|i| (i as f32 - 8.0) / 9.0).collect() };
    let goal = Tensor::<2>::from_data(TensorData::new(goal_v, [2, 8]), &device);
    let clip = Some(0.05f32); // small enough to bite
    let new_optim = || AdamWConfig::new().with_weight_decay(1e-2).with_epsilon(1e-8).with_grad_clipping(Some(burn::grad_clipping::GradientClippingConfig::Norm(0.05))).init();
    let (mut opt_a, mut opt_b) = (new_optim(), new_optim());
    let start = checkpoint::state_dict(&init);
    let (mut a, mut b) = (init.clone(), init);
    let mut kernel = PatchKernel::new(b.patch_weight_host(), 10, 64, 16);
    let kopt = AdamW::new(1e-2, 1e-8, clip);
    for step in 0..3 {
        let (planes, sparse) = kernel_batch(20 + step, 5);
        let target: Vec<f32> = (0..2 * 32 * 32).map(|i| ((i * 7919) % 13 == 0) as u8 as f32).collect();
        let y = Tensor::<4>::from_data(TensorData::new(target, [2, 1, 32, 32]), &device);
        let lr = 1e-2;
        // reference: burn end to end
        let x = Tensor::<4>::from_data(TensorData::new(planes.clone(), [2, 2, 32, 32]), &device);
        let (logits, rooms) = a.forward_sparse_heads(x, &sparse, goal.clone(), table.clone());
        let (loss, _) = objective(logits, rooms, y.clone());
        let grads = GradientsParams::from_grads(loss.backward(), &a);
        a = opt_a.step(lr, a, grads);
        // host: patch embedding and attention kernels, the rest in burn by segments
        let plan = PatchPlan::new(&planes, &sparse, 2, 32, 8);
        let mut tokens = Vec::new();
        kernel.forward(&plan, &table_v, &mut tokens);
        let t = Tensor::<3>::from_data(TensorData::new(tokens, [2, 16, 16]), &device);
        let affinity = b.affinity_tokens(Tensor::<4>::from_data(TensorData::new(planes, [2, 2, 32, 32]), &device), &sparse, goal.clone(), table.clone());
        let out = ovexp::model::host::forward_backward(&b, t, goal.clone(), affinity, |logits, rooms| objective(logits, rooms, y), step);
        kernel.backward(&plan, &out.dtokens);
        kernel.step(lr, &kopt);
        b = opt_b.step(lr, b, out.grads);
    }
    let wa = a.patch_weight_host();
    let scale = wa.iter().fold(0f32, |m, x| m.max(x.abs()));
    let d = max_abs_diff(&wa, &kernel.weight);
    // Adam normalises each gradient: a float-order difference in a near-zero gradient moves that
    // weight by up to a step; 1e-4 is 1 % of one lr = 1e-2 step (seen: 1.6e-5 for seed 11).
    assert!(d < 1e-4 * scale.max(1.0), "patch weights after 3 steps differ by {d}");
    let b = b.with_patch_weight(kernel.weight.clone());
    let (sa, sb) = (checkpoint::state_dict(&a), checkpoint::state_dict(&b));
    let names = |s: &[(String, Vec<usize>, Vec<f32>)]| s.iter().map(|(n, _, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&sa), names(&sb), "the same parameters");
    assert_eq!(names(&sa).iter().any(|n| n.starts_with("decoder.rooms.")), room_head, "{:?}", names(&sa));
    for ((name, _, va), (_, _, v0)) in sa.iter().zip(&start) {
        // both paths trained it: a step of Adam moves a weight by up to lr = 1e-2, decay alone by lr·1e-2·|w|
        // both paths trained it: Adam moves a weight with a gradient by ~lr = 1e-2 a step, the
        // decay alone by lr · 1e-2 · |w| (a path whose gradient is 0 compares nothing)
        let (moved, size) = (max_abs_diff(va, v0), v0.iter().fold(0f32, |m, x| m.max(x.abs())));
        assert!(moved > 2e-3 + 3e-4 * size, "{name} moved by {moved} only in 3 steps (max |w| {size}): no gradient reached it");
    }
    for ((name, _, va), (_, _, vb)) in sa.into_iter().zip(sb) {
        let d = max_abs_diff(&va, &vb);
        // Adam normalises each gradient, so float-order differences in near-zero gradients show
        // up at ~1e-5 after a few lr = 1e-2 steps; 1e-4 is 1 % of one step.
        assert!(d < 1e-4, "{name} differs by {d}");
    }
}

#[test]
fn host_attention_inference_equals_the_burn_model() {
    let device = Device::flex();
    let cfg: ModelConfig = serde_json::from_str(&std::fs::read_to_string(golden().join("config.json")).unwrap()).unwrap();
    let model = checkpoint::load(&golden().join("model.safetensors"), &cfg, &device).unwrap();
    let (g, _) = io_tensor::<2>("g", &device);
    // deterministic tokens: burn's backend RNG is shared with the fits running beside this test
    let values: Vec<f32> = (0..2 * 16 * cfg.patch_dim).map(|i| ((i * 7919 % 1013) as f32 / 1013.0 - 0.5) * 3.0).collect();
    let t = Tensor::<3>::from_data(TensorData::new(values, [2, 16, cfg.patch_dim]), &device);
    let reference = model.forward_tokens(t.clone(), g.clone(), None).into_data().try_to_vec::<f32>().unwrap();
    let d = max_diff(ovexp::model::host::forward(&model, t, g, None), &reference);
    assert!(d < 1e-4, "max |Δ| = {d}");
}
