//! Multi-head self-attention on the host, in blocks of query rows, without the `[B, h, n, n]`
//! matrix.
//!
//! At the paper's crop (720 → n = 2025 tokens) burn materialises eight 2025² attention maps
//! per sample, several times over through autodiff (scores, softmax, dropout mask, their
//! gradients): ~40 s of a 44 s CPU step. This kernel computes `QB` query rows at a time
//! (their rows of scores stay in cache), keeps only each row's log-sum-exp for the backward pass,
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

/// murmur3's 32-bit finaliser (32-bit multiplies, so the mask loop vectorises).
#[inline(always)]
fn fmix32(mut h: u32) -> u32 {
    h ^= h >> 16;
    h = h.wrapping_mul(0x85EB_CA6B);
    h ^= h >> 13;
    h = h.wrapping_mul(0xC2B2_AE35);
    h ^ (h >> 16)
}

/// Keep-mask scale of key `j` in the row with hash base `row`: 0 (dropped) or 1 / (1 − p).
#[inline(always)]
fn keep(row: u64, j: usize, threshold: u32, scale: f32) -> f32 {
    let h = fmix32(row as u32 ^ fmix32((j as u32).wrapping_mul(0x9E37_79B9) ^ (row >> 32) as u32));
    if h >= threshold { scale } else { 0.0 }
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

/// Query rows processed together: each pass over a key/value row serves this many queries.
const QB: usize = 4;

/// One head of one sample, laid out for the kernels: queries `[n, hd]` pre-multiplied by
/// 1/√hd, keys and values transposed to `[hd, n]` so every inner loop runs over keys.
struct Head {
    q: Vec<f32>,
    kt: Vec<f32>,
    vt: Vec<f32>,
}

fn gather_head(qkv: &[f32], s: &AttentionShape, b: usize, h: usize) -> Head {
    let (n, d, hd) = (s.tokens, s.width, s.head_dim());
    let scale = 1.0 / (hd as f32).sqrt();
    let mut head = Head { q: Vec::with_capacity(n * hd), kt: vec![0f32; hd * n], vt: vec![0f32; hd * n] };
    for t in 0..n {
        let base = (b * n + t) * 3 * d + h * hd;
        head.q.extend(qkv[base..base + hd].iter().map(|x| x * scale));
        for e in 0..hd {
            head.kt[e * n + t] = qkv[base + d + e];
            head.vt[e * n + t] = qkv[base + 2 * d + e];
        }
    }
    head
}

/// `e^x` for `x ≤ 0` to ~2 ulp, branch-free: `x = k·ln 2 + r`, |r| ≤ ln 2 / 2, a degree-6
/// Taylor polynomial for `e^r`, and `2^k` built in the exponent bits. Inputs below −87 give
/// `e^−87` (the softmax rows it serves have their maximum subtracted: terms below e^−87 are lost
/// either way). [`Avx2`] evaluates the same steps eight lanes at a time.
#[inline(always)]
fn exp_neg(x: f32) -> f32 {
    let x = x.max(-87.0);
    let t = x * std::f32::consts::LOG2_E + EXP_MAGIC;
    let k = t - EXP_MAGIC;
    let r = k * -LN2_HI + x;
    let r = k * -LN2_LO + r;
    let mut p = EXP_POLY[0];
    for c in &EXP_POLY[1..] {
        p = p * r + c;
    }
    let ki = (t.to_bits() as i32).wrapping_sub(EXP_MAGIC.to_bits() as i32);
    p * f32::from_bits((ki.wrapping_add(127) << 23) as u32)
}

/// 1.5 · 2^23: adding it rounds to an integer held in the low mantissa bits.
const EXP_MAGIC: f32 = 12_582_912.0;
const LN2_HI: f32 = 0.693_145_75;
const LN2_LO: f32 = 1.428_606_8e-6;
/// Taylor coefficients of e^r, highest degree first.
const EXP_POLY: [f32; 7] = [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0];

/// The vector primitives of the kernels. [`Portable`] is plain Rust; [`Avx2`] uses AVX2 + FMA
/// intrinsics (the compiler does not vectorise the reductions by itself) and is only
/// instantiated inside functions compiled for those features, on a CPU that has them.
trait Prims {
    /// The largest element (−∞ for none).
    fn max(x: &[f32]) -> f32;
    /// `x ← e^(x − shift)` elementwise; returns `Σ x`.
    fn exp_sum(x: &mut [f32], shift: f32) -> f32;
    /// `x[j] ← x[j] · keep(row, j)`: the dropout keep-mask of a query row.
    fn keep_mul(x: &mut [f32], row: u64, threshold: u32, scale: f32);
    /// `out [QB, n] = x [QB, hd] · mt [hd, n]` (scores, dO·Vᵀ).
    fn mul_t(x: &[f32], hd: usize, mt: &[f32], n: usize, out: &mut [f32]);
    /// `out [hd] = mt [hd, n] · row [n]` (P·V, dS·K).
    fn dots_t(row: &[f32], mt: &[f32], hd: usize, out: &mut [f32]);
    /// `mt [hd, n] += coefᵀ [hd, QB] · rows [QB, n]` (dV, dK).
    fn update_t(mt: &mut [f32], rows: &[f32], coef: &[f32], hd: usize, n: usize);
}

/// `y += a·x`.
#[inline(always)]
fn axpy(a: f32, x: &[f32], y: &mut [f32]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += a * xi;
    }
}

/// `Σ a·b`.
#[inline(always)]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

struct Portable;

impl Prims for Portable {
    #[inline(always)]
    fn max(x: &[f32]) -> f32 {
        x.iter().copied().fold(f32::NEG_INFINITY, f32::max)
    }
    #[inline(always)]
    fn exp_sum(x: &mut [f32], shift: f32) -> f32 {
        let mut sum = 0.0;
        for v in x.iter_mut() {
            *v = exp_neg(*v - shift);
            sum += *v;
        }
        sum
    }
    #[inline(always)]
    fn keep_mul(x: &mut [f32], row: u64, threshold: u32, scale: f32) {
        for (j, v) in x.iter_mut().enumerate() {
            *v *= keep(row, j, threshold, scale);
        }
    }
    #[inline(always)]
    fn mul_t(x: &[f32], hd: usize, mt: &[f32], n: usize, out: &mut [f32]) {
        out[..QB * n].fill(0.0);
        for r in 0..QB {
            for e in 0..hd {
                axpy(x[r * hd + e], &mt[e * n..(e + 1) * n], &mut out[r * n..(r + 1) * n]);
            }
        }
    }
    #[inline(always)]
    fn dots_t(row: &[f32], mt: &[f32], hd: usize, out: &mut [f32]) {
        let n = row.len();
        for e in 0..hd {
            out[e] = dot(row, &mt[e * n..(e + 1) * n]);
        }
    }
    #[inline(always)]
    fn update_t(mt: &mut [f32], rows: &[f32], coef: &[f32], hd: usize, n: usize) {
        for e in 0..hd {
            for r in 0..QB {
                axpy(coef[r * hd + e], &rows[r * n..(r + 1) * n], &mut mt[e * n..(e + 1) * n]);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
struct Avx2;

#[cfg(target_arch = "x86_64")]
mod avx2;

#[cfg(target_arch = "x86_64")]
impl Prims for Avx2 {
    // SAFETY (every method): `Avx2` is only used inside functions compiled for AVX2 + FMA,
    // called after detecting them (`multiversion!`).
    #[inline(always)]
    fn max(x: &[f32]) -> f32 {
        unsafe { avx2::max(x) }
    }
    #[inline(always)]
    fn exp_sum(x: &mut [f32], shift: f32) -> f32 {
        unsafe { avx2::exp_sum(x, shift) }
    }
    #[inline(always)]
    fn keep_mul(x: &mut [f32], row: u64, threshold: u32, scale: f32) {
        unsafe { avx2::keep_mul(x, row, threshold, scale) }
    }
    #[inline(always)]
    fn mul_t(x: &[f32], hd: usize, mt: &[f32], n: usize, out: &mut [f32]) {
        unsafe { avx2::mul_t(x, hd, mt, n, out) }
    }
    #[inline(always)]
    fn dots_t(row: &[f32], mt: &[f32], hd: usize, out: &mut [f32]) {
        unsafe { avx2::dots_t(row, mt, hd, out) }
    }
    #[inline(always)]
    fn update_t(mt: &mut [f32], rows: &[f32], coef: &[f32], hd: usize, n: usize) {
        unsafe { avx2::update_t(mt, rows, coef, hd, n) }
    }
}

/// Rows `i0..i0 + rows` of `src [n, hd]`, zero-padded to [`QB`] rows, into `dst [QB, hd]`.
#[inline(always)]
fn block_rows(src: &[f32], hd: usize, i0: usize, rows: usize, dst: &mut [f32]) {
    dst.fill(0.0);
    dst[..rows * hd].copy_from_slice(&src[i0 * hd..(i0 + rows) * hd]);
}

/// One head's forward: context rows `[n, hd]` and log-sum-exps `[n]`.
#[inline(always)]
fn forward_head<P: Prims>(head: &Head, s: &AttentionShape, mask: &Masking, bh: usize) -> (Vec<f32>, Vec<f32>) {
    let (n, hd) = (s.tokens, s.head_dim());
    let mut out = vec![0f32; n * hd];
    let mut lse = vec![0f32; n];
    let (mut sc, mut xq) = (vec![0f32; QB * n], vec![0f32; QB * hd]);
    for i0 in (0..n).step_by(QB) {
        let rows = QB.min(n - i0);
        block_rows(&head.q, hd, i0, rows, &mut xq);
        P::mul_t(&xq, hd, &head.kt, n, &mut sc);
        for r in 0..rows {
            let i = i0 + r;
            let row = &mut sc[r * n..(r + 1) * n];
            let m = P::max(row);
            let l = P::exp_sum(row, m);
            lse[i] = m + l.ln();
            if mask.on {
                P::keep_mul(row, row_hash(s, bh, i), mask.threshold, mask.scale);
            }
            let o = &mut out[i * hd..(i + 1) * hd];
            P::dots_t(row, &head.vt, hd, o);
            let inv = 1.0 / l;
            o.iter_mut().for_each(|x| *x *= inv);
        }
    }
    (out, lse)
}

/// One head's backward: `dq [n, hd]` (for the unscaled queries), `dkt`, `dvt [hd, n]`.
#[inline(always)]
fn backward_head<P: Prims>(head: &Head, dout: &[f32], out: &[f32], lse: &[f32], s: &AttentionShape, mask: &Masking, bh: usize) -> [Vec<f32>; 3] {
    let (n, hd) = (s.tokens, s.head_dim());
    let scale = 1.0 / (hd as f32).sqrt();
    let (mut dq, mut dkt, mut dvt) = (vec![0f32; n * hd], vec![0f32; hd * n], vec![0f32; hd * n]);
    let (mut p, mut ds, mut zrow) = (vec![0f32; QB * n], vec![0f32; QB * n], vec![0f32; n]);
    let (mut xq, mut xd) = (vec![0f32; QB * hd], vec![0f32; QB * hd]);
    for i0 in (0..n).step_by(QB) {
        let rows = QB.min(n - i0);
        block_rows(&head.q, hd, i0, rows, &mut xq);
        block_rows(dout, hd, i0, rows, &mut xd);
        // scores into `p`, dO·Vᵀ into `ds` (padded rows stay 0: their inputs are 0)
        P::mul_t(&xq, hd, &head.kt, n, &mut p);
        P::mul_t(&xd, hd, &head.vt, n, &mut ds);
        // dS = P ⊙ (Z ⊙ dO·Vᵀ − D) into `ds`; P ⊙ Z (the weights applied to V) into `p`
        for r in 0..rows {
            let i = i0 + r;
            let di = dot(&dout[i * hd..(i + 1) * hd], &out[i * hd..(i + 1) * hd]);
            let (pr, dr) = (&mut p[r * n..(r + 1) * n], &mut ds[r * n..(r + 1) * n]);
            P::exp_sum(pr, lse[i]);
            if mask.on {
                zrow.fill(1.0);
                P::keep_mul(&mut zrow, row_hash(s, bh, i), mask.threshold, mask.scale);
                for ((pj, dj), zj) in pr.iter_mut().zip(dr.iter_mut()).zip(&zrow) {
                    *dj = *pj * (zj * *dj - di);
                    *pj *= zj;
                }
            } else {
                for (pj, dj) in pr.iter().zip(dr.iter_mut()) {
                    *dj = *pj * (*dj - di);
                }
            }
        }
        P::update_t(&mut dvt, &p, &xd, hd, n);
        P::update_t(&mut dkt, &ds, &xq, hd, n);
        for r in 0..rows {
            let dqi = &mut dq[(i0 + r) * hd..(i0 + r + 1) * hd];
            P::dots_t(&ds[r * n..(r + 1) * n], &head.kt, hd, dqi);
            dqi.iter_mut().for_each(|x| *x *= scale);
        }
    }
    [dq, dkt, dvt]
}

/// `fn $name(args) -> ret` running `$body::<Avx2>` compiled for AVX2 + FMA where the CPU has
/// them, `$body::<Portable>` otherwise. The bodies are `#[inline(always)]`, so each copy is
/// compiled with its instruction set.
macro_rules! multiversion {
    ($name:ident => $body:ident($($arg:ident: $ty:ty),*) -> $ret:ty) => {
        fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn avx2($($arg: $ty),*) -> $ret {
                    $body::<Avx2>($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU has the features the copy is compiled for.
                    return unsafe { avx2($($arg),*) };
                }
            }
            $body::<Portable>($($arg),*)
        }
    };
}

multiversion!(forward_head_best => forward_head(head: &Head, s: &AttentionShape, mask: &Masking, bh: usize) -> (Vec<f32>, Vec<f32>));
multiversion!(backward_head_best => backward_head(head: &Head, dout: &[f32], out: &[f32], lse: &[f32], s: &AttentionShape, mask: &Masking, bh: usize) -> [Vec<f32>; 3]);

/// Forward: context `[B·n, d]` and the saved row statistics.
pub fn forward(qkv: &[f32], s: &AttentionShape) -> (Vec<f32>, AttentionSaved) {
    let (n, d) = (s.tokens, s.width);
    assert_eq!(qkv.len(), s.batch * n * 3 * d, "qkv size");
    let mask = Masking::new(s.dropout);
    let per_head: Vec<(Vec<f32>, Vec<f32>)> = (0..s.batch * s.heads)
        .into_par_iter()
        .map(|bh| {
            let head = gather_head(qkv, s, bh / s.heads, bh % s.heads);
            forward_head_best(&head, s, &mask, bh)
        })
        .collect();
    assemble(per_head, s)
}

/// The context `[B·n, d]` (heads side by side) and the saved statistics from per-head
/// `(rows [n, hd], log-sum-exps [n])` in `b·heads + h` order.
fn assemble(per_head: Vec<(Vec<f32>, Vec<f32>)>, s: &AttentionShape) -> (Vec<f32>, AttentionSaved) {
    let (n, d, hd) = (s.tokens, s.width, s.head_dim());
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
    let mask = Masking::new(s.dropout);
    let per_head: Vec<[Vec<f32>; 3]> = (0..s.batch * s.heads)
        .into_par_iter()
        .map(|bh| {
            let (b, h) = (bh / s.heads, bh % s.heads);
            let head = gather_head(qkv, s, b, h);
            let head_rows = |src: &[f32]| -> Vec<f32> {
                let mut o = Vec::with_capacity(n * hd);
                for t in 0..n {
                    o.extend_from_slice(&src[(b * n + t) * d + h * hd..(b * n + t) * d + (h + 1) * hd]);
                }
                o
            };
            let (dout, out) = (head_rows(dctx), head_rows(&saved.out));
            let lse = &saved.lse[bh * n..(bh + 1) * n];
            backward_head_best(&head, &dout, &out, lse, s, &mask, bh)
        })
        .collect();
    let mut dqkv = vec![0f32; s.batch * n * 3 * d];
    for (bh, [dq, dkt, dvt]) in per_head.into_iter().enumerate() {
        let (b, h) = (bh / s.heads, bh % s.heads);
        for t in 0..n {
            let base = (b * n + t) * 3 * d + h * hd;
            dqkv[base..base + hd].copy_from_slice(&dq[t * hd..(t + 1) * hd]);
            for e in 0..hd {
                dqkv[base + d + e] = dkt[e * n + t];
                dqkv[base + 2 * d + e] = dvt[e * n + t];
            }
        }
    }
    dqkv
}

#[cfg(test)]
mod tests {
    use super::*;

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

    /// The row-by-row scalar forward these kernels replaced (the reference of the fast path).
    fn forward_rowwise(qkv: &[f32], s: &AttentionShape) -> (Vec<f32>, AttentionSaved) {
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
        assemble(per_head, s)
    }

    /// The row-by-row scalar backward these kernels replaced.
    fn backward_rowwise(qkv: &[f32], dctx: &[f32], saved: &AttentionSaved, s: &AttentionShape) -> Vec<f32> {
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

    #[test]
    fn blocked_kernels_equal_the_row_by_row_kernels_at_the_model_head_width() {
        // 50 tokens: neither a multiple of the query block nor of the lanes
        for dropout in [0.0, 0.1] {
            let s = AttentionShape { batch: 2, tokens: 50, heads: 8, width: 64, dropout, seed: 11 };
            let qkv = inputs(&s, 3);
            let (ctx, saved) = forward(&qkv, &s);
            let (ctx_ref, saved_ref) = forward_rowwise(&qkv, &s);
            let close = |a: &[f32], b: &[f32], tol: f32, what: &str| {
                let scale = b.iter().fold(0f32, |m, x| m.max(x.abs()));
                let d = crate::model::host::max_abs_diff(a, b);
                assert!(d <= tol * scale && scale > 0.0, "dropout {dropout}, {what}: max |Δ| {d} (max |value| {scale})");
            };
            close(&ctx, &ctx_ref, 1e-5, "context");
            close(&saved.lse, &saved_ref.lse, 1e-6, "log-sum-exp");
            let dctx: Vec<f32> = (0..ctx.len()).map(|i| ((i * 13 % 7) as f32 - 3.0) / 4.0).collect();
            close(&backward(&qkv, &dctx, &saved, &s), &backward_rowwise(&qkv, &dctx, &saved_ref, &s), 1e-5, "qkv gradient");
        }
    }

    /// The AVX2 primitives against the portable ones on lengths around the vector widths
    /// (skipped, visibly, without AVX2 + FMA: [`crate::model::host::simd_available`]).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_primitives_equal_the_portable_ones() {
        if !crate::model::host::simd_available("avx2") {
            return;
        }
        #[target_feature(enable = "avx2,fma")]
        unsafe fn check(len: usize) {
            let x: Vec<f32> = (0..len).map(|i| ((i * 37 % 101) as f32 - 50.0) / 7.0).collect();
            let y: Vec<f32> = (0..len).map(|i| ((i * 53 % 97) as f32 - 48.0) / 9.0).collect();
            let close = |a: f32, b: f32, what: &str| assert!((a - b).abs() <= 1e-5 * (1.0 + b.abs()), "len {len}, {what}: {a} vs {b}");
            // SAFETY: the caller runs this with AVX2 + FMA.
            close(unsafe { avx2::dot(&x, &y) }, dot(&x, &y), "dot");
            assert_eq!(Avx2::max(&x), Portable::max(&x), "len {len}, max");
            // the register-tiled products, on the head width of the model (8) and a narrower one
            for hd in [8usize, 3] {
                let xq: Vec<f32> = (0..QB * hd).map(|i| ((i * 29 % 13) as f32 - 6.0) / 5.0).collect();
                let mt: Vec<f32> = (0..hd * len).map(|i| ((i * 41 % 23) as f32 - 11.0) / 8.0).collect();
                let rows: Vec<f32> = (0..QB * len).map(|i| ((i * 17 % 19) as f32 - 9.0) / 6.0).collect();
                let (mut oa, mut op) = (vec![f32::NAN; QB * len], vec![f32::NAN; QB * len]);
                Avx2::mul_t(&xq, hd, &mt, len, &mut oa);
                Portable::mul_t(&xq, hd, &mt, len, &mut op);
                oa.iter().zip(&op).for_each(|(a, b)| close(*a, *b, "mul_t"));
                let (mut da, mut dp) = (vec![0f32; hd], vec![0f32; hd]);
                Avx2::dots_t(&x, &mt, hd, &mut da);
                Portable::dots_t(&x, &mt, hd, &mut dp);
                da.iter().zip(&dp).for_each(|(a, b)| close(*a, *b, "dots_t"));
                let (mut ua, mut up) = (mt.clone(), mt.clone());
                Avx2::update_t(&mut ua, &rows, &xq, hd, len);
                Portable::update_t(&mut up, &rows, &xq, hd, len);
                ua.iter().zip(&up).for_each(|(a, b)| close(*a, *b, "update_t"));
            }
            let (mut ea, mut ep) = (x.clone(), x.clone());
            let m = Portable::max(&x);
            close(Avx2::exp_sum(&mut ea, m), Portable::exp_sum(&mut ep, m), "exp sum");
            ea.iter().zip(&ep).for_each(|(a, b)| close(*a, *b, "exp"));
            let mask = Masking::new(0.3);
            let (mut ka, mut kp) = (vec![1.0f32; len], vec![1.0f32; len]);
            Avx2::keep_mul(&mut ka, 0x1234_5678_9abc_def0, mask.threshold, mask.scale);
            Portable::keep_mul(&mut kp, 0x1234_5678_9abc_def0, mask.threshold, mask.scale);
            assert_eq!(ka, kp, "len {len}, keep mask");
        }
        for len in [0, 1, 7, 8, 9, 15, 16, 17, 31, 32, 33, 100, 2025] {
            // SAFETY: the features were detected above.
            unsafe { check(len) };
        }
    }

    /// Elsewhere there is no AVX2 copy: the skip is reported (and fatal where declared).
    #[cfg(not(target_arch = "x86_64"))]
    #[test]
    fn avx2_primitives_equal_the_portable_ones() {
        assert!(!crate::model::host::simd_available("avx2"));
    }

    #[test]
    fn the_polynomial_exp_is_within_3_ulp_of_exp_on_the_softmax_range() {
        let mut worst = 0f32;
        for i in 0..=200_000 {
            let x = -87.0 * i as f32 / 200_000.0;
            let b = x.exp();
            let a = exp_neg(x);
            let ulp = (a - b).abs() / (b * f32::EPSILON);
            assert!(!ulp.is_nan(), "exp_neg({x}) = {a}"); // `f32::max` would drop a NaN
            worst = worst.max(ulp);
        }
        assert!(worst <= 3.0, "{worst} ulp");
        assert_eq!(exp_neg(0.0), 1.0);
        assert!(exp_neg(-1000.0) > 0.0 && exp_neg(-1000.0) < 1e-37);
    }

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
            let d = crate::model::host::max_abs_diff(&ctx, &r);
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
