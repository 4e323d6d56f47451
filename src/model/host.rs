//! The CPU training step: burn for the small dense layers, host kernels for the two parts
//! burn is slow at on a CPU — the patch embedding ([`super::patch_kernel`]) and the attention
//! core ([`super::attention`]).
//!
//! The graph runs in segments cut at each attention core: segment 0 is conditioning + the
//! first input projection, segment `s` is layer `s − 1`'s output side + layer `s`'s input
//! projection, the last one ends with the decoder and the loss. Each segment starts from
//! fresh leaf tensors; the backward pass runs the segments last to first, passing the
//! gradient of each cut through the host attention backward and into the previous segment
//! as a surrogate `Σ out · ∂out`. The parameter gradients are the same as one autodiff pass
//! over [`GoalPredictor::forward_tokens`] (tested in `tests/it/model.rs`).

use burn::optim::{GradientsAccumulator, GradientsParams};
use burn::tensor::{Tensor, TensorData};

use super::GoalPredictor;
use super::attention::{self, AttentionShape};
use super::profile::span;

fn host<const D: usize>(t: &Tensor<D>) -> Vec<f32> {
    t.to_data().convert::<f32>().try_into_vec::<f32>().expect("f32 tensor")
}

fn leaf(v: Vec<f32>, dims: [usize; 3], like: &Tensor<3>) -> Tensor<3> {
    Tensor::<3>::from_data(TensorData::new(v, dims), &like.device()).require_grad()
}

/// What one training step's forward + backward produced.
pub struct StepGrads {
    /// The loss value.
    pub loss: f64,
    /// Gradients of every burn parameter the step used (all but the patch-embedding weight).
    pub grads: GradientsParams,
    /// Gradient of the token embeddings `[B·n, D]`, for the patch kernel's backward.
    pub dtokens: Vec<f32>,
}

fn shape(model: &GoalPredictor, layer: usize, b: usize, n: usize, width: usize, dropout: bool, seed: u64) -> AttentionShape {
    let l = &model.encoder.layers[layer];
    AttentionShape {
        batch: b,
        tokens: n,
        heads: l.heads,
        width,
        dropout: if dropout { l.dropout.prob as f32 } else { 0.0 },
        seed: seed ^ (layer as u64 + 1).wrapping_mul(0xA076_1D64_78BD_642F),
    }
}

/// Forward + backward on an autodiff device.
///
/// `tokens [B, n, D]` are the patch embeddings without bias, `affinity [B, n, d']` the
/// model's goal-affinity tokens when it has them ([`GoalPredictor::affinity_tokens`], built on
/// the same autodiff device so their gradients flow); `loss` maps the goal logits
/// `[B, 1, M, M]` and the room-type logits `[B, R, M/k, M/k]` (with `model.room_head`) to the
/// scalar to minimise and the scalar to report (the goal's loss alone). `seed` drives the attention dropout (burn's own dropout layers
/// use the device's seed).
pub fn forward_backward(
    model: &GoalPredictor,
    tokens: Tensor<3>,
    goal: Tensor<2>,
    affinity: Option<Tensor<3>>,
    loss: impl FnOnce(Tensor<4>, Option<Tensor<4>>) -> (Tensor<1>, Tensor<1>),
    seed: u64,
) -> StepGrads {
    let [b, n, _] = tokens.dims();
    let g = (n as f64).sqrt().round() as usize;
    let tokens = tokens.require_grad();
    let mut acc = GradientsAccumulator::<GoalPredictor>::new();
    let fwd = span("dense.fwd");
    // Forward, segment by segment; keep each segment's outputs (graph) and cut inputs (leaves).
    let z0 = model.condition(tokens.clone() + model.patch_embed.bias.val().unsqueeze::<3>(), goal, affinity);
    let width = z0.dims()[2];
    let mut outs: Vec<(Tensor<3>, Tensor<2>)> = Vec::new(); // (z_s, qkv_s) per layer
    let mut saved = Vec::new();
    let mut cuts: Vec<(Tensor<3>, Tensor<3>)> = Vec::new(); // (z leaf, ctx leaf) after layer s
    let mut z = z0;
    for (i, layer) in model.encoder.layers.iter().enumerate() {
        let qkv = layer.qkv(z.clone());
        let s = shape(model, i, b, n, width, true, seed);
        let qkv_host = host(&qkv);
        let (ctx, sv) = {
            let _t = span("attention.fwd");
            attention::forward(&qkv_host, &s)
        };
        let (zl, cl) = (leaf(host(&z), [b, n, width], &z), leaf(ctx, [b, n, width], &z));
        outs.push((z, qkv));
        saved.push(sv);
        z = layer.finish(zl.clone(), cl.clone(), model.gelu);
        cuts.push((zl, cl));
    }
    let (goal_logits, room_logits) = model.decode_heads(z, [b, g, g]);
    let (l, reported) = loss(goal_logits, room_logits);
    let loss_value = host(&reported)[0] as f64;
    drop(fwd);
    // Backward, last segment first (the span includes the attention's, as the forward's does).
    let _bwd = span("dense.bwd");
    let mut grads = l.backward();
    for i in (0..model.encoder.layers.len()).rev() {
        let (zl, cl) = &cuts[i];
        let dz = zl.grad(&grads).map(|t| host(&t));
        let dctx = cl.grad(&grads).map(|t| host(&t));
        acc.accumulate(model, GradientsParams::from_grads(grads, model));
        let (z_s, qkv_s) = &outs[i];
        let s = shape(model, i, b, n, width, true, seed);
        let dctx = dctx.unwrap_or_else(|| vec![0.0; b * n * width]);
        let qkv_host = host(qkv_s);
        let dqkv = {
            let _t = span("attention.bwd");
            attention::backward(&qkv_host, &dctx, &saved[i], &s)
        };
        let device = z_s.device();
        let mut surrogate = (qkv_s.clone() * Tensor::<2>::from_data(TensorData::new(dqkv, [b * n, 3 * width]), &device)).sum();
        if let Some(dz) = dz {
            surrogate = surrogate + (z_s.clone() * Tensor::<3>::from_data(TensorData::new(dz, [b, n, width]), &device)).sum();
        }
        grads = surrogate.backward();
    }
    let dtokens = tokens.grad(&grads).map(|t| host(&t)).unwrap_or_else(|| vec![0.0; tokens.shape().num_elements()]);
    acc.accumulate(model, GradientsParams::from_grads(grads, model));
    StepGrads { loss: loss_value, grads: acc.grads(), dtokens }
}

/// Inference with the host attention (no dropout), on any CPU device.
///
/// # Shapes
/// tokens `[B, n, D]` (no bias), goal `[B, C]`, affinity `[B, n, d']` → logits `[B, 1, M, M]`.
pub fn forward(model: &GoalPredictor, tokens: Tensor<3>, goal: Tensor<2>, affinity: Option<Tensor<3>>) -> Tensor<4> {
    forward_heads(model, tokens, goal, affinity).0
}

/// [`forward`] with the room-type logits `[B, R, M/k, M/k]` of [`GoalPredictor::decode_heads`].
pub fn forward_heads(model: &GoalPredictor, tokens: Tensor<3>, goal: Tensor<2>, affinity: Option<Tensor<3>>) -> (Tensor<4>, Option<Tensor<4>>) {
    let [b, n, _] = tokens.dims();
    let g = (n as f64).sqrt().round() as usize;
    let mut z = model.condition(tokens + model.patch_embed.bias.val().unsqueeze::<3>(), goal, affinity);
    let width = z.dims()[2];
    for (i, layer) in model.encoder.layers.iter().enumerate() {
        let qkv = layer.qkv(z.clone());
        let (ctx, _) = attention::forward(&host(&qkv), &shape(model, i, b, n, width, false, 0));
        let ctx = Tensor::<3>::from_data(TensorData::new(ctx, [b, n, width]), &z.device());
        z = layer.finish(z, ctx, model.gelu);
    }
    model.decode_heads(z, [b, g, g])
}

/// Whether a test may run the SIMD path `feature` of the host kernels on this CPU.
///
/// For tests that compare a SIMD path with its portable reference: on a CPU without
/// `feature` the test prints `SKIPPED: <test>: this CPU lacks <feature>` to stderr and
/// returns `false` (the caller skips the comparison), so a pass that compared nothing is
/// visible in `cargo test -- --nocapture` output (and in a failing test's captured stderr).
///
/// `feature` is `"avx2"` (AVX2 + FMA, what the AVX2 copies are compiled for) or `"avx512f"`.
///
/// The environment variable `OVEXP_REQUIRE_SIMD` makes the skip fatal: a comma-separated list
/// of those names (`OVEXP_REQUIRE_SIMD=avx2,avx512f`), or `all`, declares that the machine
/// has them, and a test that finds one of them missing panics instead of skipping (a CI
/// machine that lost its AVX-512, or a build whose detection broke, fails rather than passing
/// without comparing). A name other than those panics too, so a misspelt requirement cannot
/// quietly require nothing. Unset or empty: nothing is required.
#[cfg(test)]
pub(crate) fn simd_available(feature: &str) -> bool {
    #[cfg(target_arch = "x86_64")]
    let present = match feature {
        "avx2" => std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma"),
        "avx512f" => std::arch::is_x86_feature_detected!("avx512f"),
        _ => false,
    };
    #[cfg(not(target_arch = "x86_64"))]
    let present = false;
    let thread = std::thread::current();
    let test = thread.name().unwrap_or("<unnamed test>");
    match simd_decision(feature, present, &std::env::var("OVEXP_REQUIRE_SIMD").unwrap_or_default()) {
        Ok(true) => true,
        Ok(false) => {
            eprintln!("SKIPPED: {test}: this CPU lacks {}", lacks(feature));
            false
        }
        Err(e) => panic!("{test}: {e}"),
    }
}

/// `max |a − b|` for the kernels' equality tests: NaN where any difference is NaN (a fold with
/// `f32::max` drops NaNs, so a kernel writing NaN — or leaving a NaN-filled output unwritten —
/// would pass every `d < tol`), and the lengths must match (`zip` would compare a prefix).
#[cfg(test)]
pub(crate) fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len(), "compared slices differ in length");
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, |m, d| if d > m || d.is_nan() { d } else { m })
}

#[cfg(test)]
const SIMD_FEATURES: [&str; 2] = ["avx2", "avx512f"];

#[cfg(test)]
fn lacks(feature: &str) -> &str {
    if feature == "avx2" { "avx2 + fma" } else { feature }
}

/// [`simd_available`]'s decision for a CPU that has `feature` or not (`present`) under
/// `OVEXP_REQUIRE_SIMD = required`: run (`Ok(true)`), skip (`Ok(false)`), or fail.
#[cfg(test)]
fn simd_decision(feature: &str, present: bool, required: &str) -> Result<bool, String> {
    if !SIMD_FEATURES.contains(&feature) {
        return Err(format!("unknown SIMD feature {feature:?} (one of {SIMD_FEATURES:?})"));
    }
    let mut declared = false;
    for name in required.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if name != "all" && !SIMD_FEATURES.contains(&name) {
            return Err(format!("OVEXP_REQUIRE_SIMD={required:?}: unknown feature {name:?} (one of {SIMD_FEATURES:?}, or all)"));
        }
        declared |= name == "all" || name == feature;
    }
    match (present, declared) {
        (true, _) => Ok(true),
        (false, false) => Ok(false),
        (false, true) => Err(format!("this CPU lacks {}, but OVEXP_REQUIRE_SIMD={required:?} declares that the machine has {feature}", lacks(feature))),
    }
}

#[cfg(test)]
mod tests {
    use super::{max_abs_diff, simd_decision};

    #[test]
    fn max_abs_diff_keeps_nans_and_checks_lengths() {
        assert_eq!(max_abs_diff(&[1.0, 2.0, 3.0], &[1.0, 2.5, 2.0]), 1.0);
        assert!(max_abs_diff(&[1.0, f32::NAN, 3.0], &[1.0, 2.0, 3.0]).is_nan());
        assert!(max_abs_diff(&[f32::NAN, 0.0], &[0.0, 5.0]).is_nan(), "a NaN is not replaced by a later difference");
        assert!(std::panic::catch_unwind(|| max_abs_diff(&[1.0], &[1.0, 2.0])).is_err());
    }

    /// The helper of the SIMD tests: a present feature runs, a missing one skips unless
    /// `OVEXP_REQUIRE_SIMD` declares it (by name or `all`), and unknown names are errors.
    #[test]
    fn a_missing_simd_feature_skips_unless_declared_and_then_fails() {
        for required in ["", "avx2", "avx512f", "avx2,avx512f", " avx2 , avx512f ", "all"] {
            assert_eq!(simd_decision("avx2", true, required), Ok(true), "{required:?}");
            assert_eq!(simd_decision("avx512f", true, required), Ok(true), "{required:?}");
        }
        assert_eq!(simd_decision("avx512f", false, ""), Ok(false));
        assert_eq!(simd_decision("avx512f", false, "avx2"), Ok(false));
        let e = simd_decision("avx512f", false, "avx2,avx512f").unwrap_err();
        assert!(e.contains("lacks avx512f") && e.contains("declares that the machine has avx512f"), "{e}");
        assert!(simd_decision("avx512f", false, "all").is_err());
        assert!(simd_decision("avx2", false, "avx2").unwrap_err().contains("lacks avx2 + fma"));
        assert!(simd_decision("avx2", true, "avx512").unwrap_err().contains("unknown feature \"avx512\""), "a misspelt requirement");
        assert!(simd_decision("sse9", true, "").is_err(), "an unknown feature asked for");
    }
}
