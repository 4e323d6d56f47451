//! The burn goal predictor against the PyTorch reference (`tests/reference/ovexp_model.py`,
//! fixture by `tests/reference/gen_golden.py`): same logits to 1e-4 from the same checkpoint,
//! folded path included; checkpoint round trip; output shapes for P = 16/24/36.

use std::path::Path;

use burn::tensor::{Device, Tensor, TensorData};
use ovexp::model::{ModelConfig, checkpoint};

fn golden() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/golden")
}

fn io_tensor<const D: usize>(name: &str, device: &Device) -> (Tensor<D>, Vec<f32>) {
    let bytes = std::fs::read(golden().join("io.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let t = st.tensor(name).unwrap();
    let v: Vec<f32> = t.data().chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
    let shape: [usize; D] = t.shape().try_into().unwrap();
    (Tensor::<D>::from_data(TensorData::new(v.clone(), shape), device), v)
}

fn max_diff(a: Tensor<4>, b: &[f32]) -> f32 {
    let a: Vec<f32> = a.into_data().try_to_vec::<f32>().unwrap();
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

#[test]
fn burn_model_matches_the_pytorch_reference() {
    let device = Device::flex();
    let cfg: ModelConfig = serde_json::from_str(&std::fs::read_to_string(golden().join("config.json")).unwrap()).unwrap();
    let model = checkpoint::load(&golden().join("model.safetensors"), &cfg, &device).unwrap();
    let (x, _) = io_tensor::<4>("x", &device);
    let (g, _) = io_tensor::<2>("g", &device);
    let (_, expected) = io_tensor::<4>("logits", &device);
    let d = max_diff(model.forward(x, g.clone()), &expected);
    assert!(d < 1e-4, "max |Δ| = {d}");
    let (s, _) = io_tensor::<4>("s", &device);
    let (table, _) = io_tensor::<2>("table", &device);
    let (_, expected) = io_tensor::<4>("logits_folded", &device);
    let d = max_diff(model.forward_folded(s, g, table), &expected);
    assert!(d < 1e-4, "folded: max |Δ| = {d}");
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
    use ovexp::model::SparseClasses;
    let device = Device::flex();
    let cfg: ModelConfig = serde_json::from_str(&std::fs::read_to_string(golden().join("config.json")).unwrap()).unwrap();
    let model = checkpoint::load(&golden().join("model.safetensors"), &cfg, &device).unwrap();
    let (s, sv) = io_tensor::<4>("s", &device); // [2, 7, 32, 32]
    let (g, _) = io_tensor::<2>("g", &device);
    let (table, _) = io_tensor::<2>("table", &device);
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
    assert!(d < 1e-4, "max |Δ| = {d}");
}
