//! Text features as a test-time dense-feature sensor gives them (the evaluation's
//! open-vocabulary maps, `crate::eval::openvocab`) and as training draws them to match
//! (`[data.features]`): the shipped raw-name table and the modality-gap perturbation.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// The shipped all-MiniLM-L6-v2 table of every raw name of vocabulary `hm3dsem-ovexp92` (its
/// categories' and its unseen split's, structural names left out: [`super::vocabulary_raw_names`]):
/// what the procedural generator names its instances with (`datasets/embeddings/README.md`).
pub const PROCEDURAL_RAW_NAMES: &[u8] = include_bytes!("../../datasets/embeddings/minilm-hm3dsem-ovexp92-raw-names.safetensors");

/// A unit vector at cosine `cosine` to `f` (normalised): `c·f̂ + √(1 − c²)·u`, `u` a uniformly
/// random unit vector orthogonal to `f`, scaled by `|f|`.
pub fn noisy_feature(f: &[f32], cosine: f32, rng: &mut ChaCha8Rng) -> Vec<f32> {
    let norm = f.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    let fh: Vec<f32> = f.iter().map(|v| v / norm).collect();
    // a Gaussian vector, made orthogonal to f̂ and normalised
    let mut u: Vec<f32> = (0..f.len()).map(|_| gaussian(rng)).collect();
    let dot: f32 = u.iter().zip(&fh).map(|(a, b)| a * b).sum();
    for (a, b) in u.iter_mut().zip(&fh) {
        *a -= dot * b;
    }
    let un = u.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-12);
    let s = (1.0 - cosine * cosine).max(0.0).sqrt();
    fh.iter().zip(&u).map(|(a, b)| norm * (cosine * a + s * b / un)).collect()
}

/// A standard normal draw (Box–Muller).
pub fn gaussian(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}
