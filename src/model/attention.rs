//! Multi-head self-attention on the host, row by row, without the `[B, h, n, n]` matrix.
//!
//! At the paper's crop (720 → n = 2025 tokens) burn materialises eight 2025² attention maps
//! per sample, several times over through autodiff (scores, softmax, dropout mask, their
//! gradients): ~40 s of a 44 s CPU step. This kernel computes one query row at a time
//! (a row of scores fits in L1), keeps only the row's log-sum-exp for the backward pass,
//! and recomputes probabilities there — the FlashAttention recurrence, specialised to the
//! small head width of this model (d' / h = 8).
//!
//! Dropout on the attention probabilities (PyTorch's `MultiheadAttention(dropout=…)`) uses a
//! counter-based hash of (seed, batch, head, query, key), so the backward pass regenerates
//! exactly the forward mask without storing it.
//!
//! Layout: `qkv [B·n, 3·d]` as the fused input projection produces it (q, k, v, then heads
//! inside each), context `[B·n, d]` (heads concatenated), as `EncoderLayer::forward`.

use rayon::prelude::*;

/// Shapes and settings of one attention call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttentionShape {
    pub batch: usize,
    pub tokens: usize,
    pub heads: usize,
    /// Model width d (heads × head width).
    pub width: usize,
    /// Dropout probability on the attention weights (0 in evaluation).
    pub dropout: f32,
    pub seed: u64,
}

impl AttentionShape {
    fn head_dim(&self) -> usize {
        self.width / self.heads
    }
}

/// What the backward pass needs besides the inputs: each row's log-sum-exp, `[B·h·n]`.
#[derive(Debug, Clone, Default)]
pub struct AttentionSaved {
    pub lse: Vec<f32>,
    pub out: Vec<f32>,
}

#[inline]
fn splitmix(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// Keep-mask scale of key `j` in the row with hash base `row`: 0 (dropped) or 1 / (1 − p).
#[inline]
fn keep(row: u64, j: usize, threshold: u32, scale: f32) -> f32 {
    if (splitmix(row ^ (j as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93)) >> 32) as u32 >= threshold { scale } else { 0.0 }
}

/// Gathers head `h` of part `part` (0 q, 1 k, 2 v) of sample `b` into `[n, hd]`.
fn gather(qkv: &[f32], s: &AttentionShape, b: usize, h: usize, part: usize) -> Vec<f32> {
    let (n, d, hd) = (s.tokens, s.width, s.head_dim());
    let mut out = Vec::with_capacity(n * hd);
    for t in 0..n {
        let base = (b * n + t) * 3 * d + part * d + h * hd;
        out.extend_from_slice(&qkv[base..base + hd]);
    }
    out
}

struct Masking {
    on: bool,
    threshold: u32,
    scale: f32,
}

impl Masking {
    fn new(p: f32) -> Self {
        Masking { on: p > 0.0, threshold: ((p as f64) * 4_294_967_296.0).min(4_294_967_295.0) as u32, scale: 1.0 / (1.0 - p) }
    }
}

fn row_hash(s: &AttentionShape, bh: usize, i: usize) -> u64 {
    splitmix(s.seed ^ splitmix(((bh * s.tokens + i) as u64).wrapping_add(1)))
}

/// Forward: context `[B·n, d]` and the saved row statistics.
pub fn forward(qkv: &[f32], s: &AttentionShape) -> (Vec<f32>, AttentionSaved) {
    let (n, d, hd) = (s.tokens, s.width, s.head_dim());
    assert_eq!(qkv.len(), s.batch * n * 3 * d, "qkv size");
    let scale = 1.0 / (hd as f32).sqrt();
    let mask = Masking::new(s.dropout);
    let per_head: Vec<(Vec<f32>, Vec<f32>)> = (0..s.batch * s.heads)
        .into_par_iter()
        .map(|bh| {
            let (b, h) = (bh / s.heads, bh % s.heads);
            let (q, k, v) = (gather(qkv, s, b, h, 0), gather(qkv, s, b, h, 1), gather(qkv, s, b, h, 2));
            let mut out = vec![0f32; n * hd];
            let mut lse = vec![0f32; n];
            let mut row = vec![0f32; n];
            for i in 0..n {
                let qi = &q[i * hd..(i + 1) * hd];
                let mut m = f32::NEG_INFINITY;
                for (j, r) in row.iter_mut().enumerate() {
                    let kj = &k[j * hd..(j + 1) * hd];
                    let mut dot = 0.0;
                    for e in 0..hd {
                        dot += qi[e] * kj[e];
                    }
                    *r = dot * scale;
                    m = m.max(*r);
                }
                let mut l = 0.0;
                for r in row.iter_mut() {
                    *r = (*r - m).exp();
                    l += *r;
                }
                lse[i] = m + l.ln();
                let inv = 1.0 / l;
                let oi = &mut out[i * hd..(i + 1) * hd];
                let rh = row_hash(s, bh, i);
                for (j, &p) in row.iter().enumerate() {
                    let a = if mask.on { p * inv * keep(rh, j, mask.threshold, mask.scale) } else { p * inv };
                    if a != 0.0 {
                        let vj = &v[j * hd..(j + 1) * hd];
                        for e in 0..hd {
                            oi[e] += a * vj[e];
                        }
                    }
                }
            }
            (out, lse)
        })
        .collect();
    let mut ctx = vec![0f32; s.batch * n * d];
    let mut saved = AttentionSaved { lse: Vec::with_capacity(s.batch * s.heads * n), out: Vec::new() };
    for (bh, (out, lse)) in per_head.into_iter().enumerate() {
        let (b, h) = (bh / s.heads, bh % s.heads);
        for t in 0..n {
            ctx[(b * n + t) * d + h * hd..(b * n + t) * d + (h + 1) * hd].copy_from_slice(&out[t * hd..(t + 1) * hd]);
        }
        saved.lse.extend_from_slice(&lse);
    }
    saved.out = ctx.clone();
    (ctx, saved)
}

/// Backward: the gradient of `qkv [B·n, 3·d]` for the context gradient `dctx [B·n, d]`.
pub fn backward(qkv: &[f32], dctx: &[f32], saved: &AttentionSaved, s: &AttentionShape) -> Vec<f32> {
    let (n, d, hd) = (s.tokens, s.width, s.head_dim());
    assert_eq!(dctx.len(), s.batch * n * d, "context gradient size");
    let scale = 1.0 / (hd as f32).sqrt();
    let mask = Masking::new(s.dropout);
    let per_head: Vec<[Vec<f32>; 3]> = (0..s.batch * s.heads)
        .into_par_iter()
        .map(|bh| {
            let (b, h) = (bh / s.heads, bh % s.heads);
            let (q, k, v) = (gather(qkv, s, b, h, 0), gather(qkv, s, b, h, 1), gather(qkv, s, b, h, 2));
            let head_rows = |src: &[f32]| -> Vec<f32> {
                let mut o = Vec::with_capacity(n * hd);
                for t in 0..n {
                    o.extend_from_slice(&src[(b * n + t) * d + h * hd..(b * n + t) * d + (h + 1) * hd]);
                }
                o
            };
            let (dout, out) = (head_rows(dctx), head_rows(&saved.out));
            let lse = &saved.lse[bh * n..(bh + 1) * n];
            let (mut dq, mut dk, mut dv) = (vec![0f32; n * hd], vec![0f32; n * hd], vec![0f32; n * hd]);
            for i in 0..n {
                let qi = &q[i * hd..(i + 1) * hd];
                let doi = &dout[i * hd..(i + 1) * hd];
                let di: f32 = doi.iter().zip(&out[i * hd..(i + 1) * hd]).map(|(a, b)| a * b).sum();
                let rh = row_hash(s, bh, i);
                let mut dqi = [0f32; 64];
                let dqi = &mut dqi[..hd];
                for j in 0..n {
                    let kj = &k[j * hd..(j + 1) * hd];
                    let vj = &v[j * hd..(j + 1) * hd];
                    let mut dot = 0.0;
                    let mut dov = 0.0;
                    for e in 0..hd {
                        dot += qi[e] * kj[e];
                        dov += doi[e] * vj[e];
                    }
                    let p = (dot * scale - lse[i]).exp();
                    let z = if mask.on { keep(rh, j, mask.threshold, mask.scale) } else { 1.0 };
                    let a = p * z;
                    let dvj = &mut dv[j * hd..(j + 1) * hd];
                    for e in 0..hd {
                        dvj[e] += a * doi[e];
                    }
                    let ds = p * (z * dov - di) * scale;
                    let dkj = &mut dk[j * hd..(j + 1) * hd];
                    for e in 0..hd {
                        dqi[e] += ds * kj[e];
                        dkj[e] += ds * qi[e];
                    }
                }
                dq[i * hd..(i + 1) * hd].copy_from_slice(dqi);
            }
            [dq, dk, dv]
        })
        .collect();
    let mut dqkv = vec![0f32; s.batch * n * 3 * d];
    for (bh, parts) in per_head.into_iter().enumerate() {
        let (b, h) = (bh / s.heads, bh % s.heads);
        for (part, g) in parts.iter().enumerate() {
            for t in 0..n {
                let base = (b * n + t) * 3 * d + part * d + h * hd;
                dqkv[base..base + hd].copy_from_slice(&g[t * hd..(t + 1) * hd]);
            }
        }
    }
    dqkv
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inputs(s: &AttentionShape, seed: u64) -> Vec<f32> {
        (0..s.batch * s.tokens * 3 * s.width).map(|i| ((splitmix(seed ^ i as u64) >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 2.0).collect()
    }

    /// The textbook formula with the full matrix.
    fn reference(qkv: &[f32], s: &AttentionShape) -> Vec<f32> {
        let (n, d, hd) = (s.tokens, s.width, s.head_dim());
        let mask = Masking::new(s.dropout);
        let mut ctx = vec![0f32; s.batch * n * d];
        for b in 0..s.batch {
            for h in 0..s.heads {
                let at = |t: usize, part: usize, e: usize| qkv[(b * n + t) * 3 * d + part * d + h * hd + e];
                for i in 0..n {
                    let scores: Vec<f64> = (0..n).map(|j| (0..hd).map(|e| (at(i, 0, e) * at(j, 1, e)) as f64).sum::<f64>() / (hd as f64).sqrt()).collect();
                    let m = scores.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                    let z: f64 = scores.iter().map(|x| (x - m).exp()).sum();
                    let rh = row_hash(s, b * s.heads + h, i);
                    for e in 0..hd {
                        ctx[(b * n + i) * d + h * hd + e] = (0..n)
                            .map(|j| {
                                let keepj = if mask.on { keep(rh, j, mask.threshold, mask.scale) as f64 } else { 1.0 };
                                (scores[j] - m).exp() / z * keepj * at(j, 2, e) as f64
                            })
                            .sum::<f64>() as f32;
                    }
                }
            }
        }
        ctx
    }

    #[test]
    fn row_kernel_equals_the_full_matrix_formula() {
        for dropout in [0.0, 0.3] {
            let s = AttentionShape { batch: 2, tokens: 37, heads: 2, width: 8, dropout, seed: 5 };
            let qkv = inputs(&s, 1);
            let (ctx, _) = forward(&qkv, &s);
            let r = reference(&qkv, &s);
            let d = ctx.iter().zip(&r).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(d < 1e-5, "dropout {dropout}: max |Δ| {d}");
        }
    }

    #[test]
    fn backward_matches_finite_differences_with_and_without_dropout() {
        for dropout in [0.0, 0.25] {
            let s = AttentionShape { batch: 1, tokens: 9, heads: 2, width: 4, dropout, seed: 9 };
            let qkv = inputs(&s, 2);
            let w: Vec<f32> = (0..s.tokens * s.width).map(|i| ((i * 7 % 5) as f32 - 2.0) / 3.0).collect();
            let loss = |x: &[f32]| -> f64 { forward(x, &s).0.iter().zip(&w).map(|(a, b)| (*a as f64) * (*b as f64)).sum() };
            let (_, saved) = forward(&qkv, &s);
            let g = backward(&qkv, &w, &saved, &s);
            for idx in (0..qkv.len()).step_by(3) {
                let (mut up, mut down) = (qkv.clone(), qkv.clone());
                up[idx] += 1e-2;
                down[idx] -= 1e-2;
                let fd = (loss(&up) - loss(&down)) / 2e-2;
                assert!((fd - g[idx] as f64).abs() < 2e-3, "dropout {dropout}, qkv[{idx}]: analytic {} vs numeric {fd}", g[idx]);
            }
        }
    }

    #[test]
    fn dropout_drops_about_p_of_the_weights_and_depends_on_the_seed() {
        let m = Masking::new(0.1);
        let s = AttentionShape { batch: 1, tokens: 100, heads: 1, width: 8, dropout: 0.1, seed: 3 };
        let dropped = (0..100).flat_map(|i| (0..100).map(move |j| (i, j))).filter(|&(i, j)| keep(row_hash(&s, 0, i), j, m.threshold, m.scale) == 0.0).count();
        assert!((800..1200).contains(&dropped), "{dropped} of 10000 dropped at p = 0.1");
        let s2 = AttentionShape { seed: 4, ..s };
        let same = (0..100).filter(|&j| keep(row_hash(&s, 0, 0), j, m.threshold, m.scale) == keep(row_hash(&s2, 0, 0), j, m.threshold, m.scale)).count();
        assert!(same < 100, "another seed gives another mask");
    }
}
