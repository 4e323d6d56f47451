//! A CPU kernel for the patch embedding of the sparse training path, outside burn's autodiff.
//!
//! The patch embedding holds ~99 % of the model's parameters (`[C + 2, P², D]`, 50 M at
//! C = 384) but its input is sparse: two structural planes and a few class weights per cell.
//! burn's generic path spends most of a step there (the folded matmul, a gather/scatter through
//! autodiff, and AdamW over 50 M weights as ~15 tensor ops). This kernel does the same
//! arithmetic directly:
//!
//! - **forward**: `W'_k = E_k·W` for the classes the batch uses (one GEMM), then every token is
//!   the sum of its entries' folded rows; a patch lying entirely inside one class with weight 1
//!   (most of a map: background `other`, open floor) adds one precomputed row sum instead of P²
//!   rows;
//! - **backward**: the gradient of the folded rows `G` is the transpose scatter, and
//!   `∂W = Eᵀ·G` (one GEMM);
//! - **AdamW**: one fused pass over the weights, the same update as burn's `AdamW` (and
//!   PyTorch's), with optional per-tensor gradient-norm clipping as burn applies it.
//!
//! [`PatchPlan`] (the batch's sparse structure) is built on a loader thread; the training step
//! feeds the kernel's tokens into the rest of the model as a leaf tensor and hands their
//! gradient back ([`super::GoalPredictor::forward_tokens`]). Tested equal to
//! [`super::GoalPredictor::forward_sparse`] and to burn's AdamW step in `tests/it/model.rs`.

use rayon::prelude::*;

use super::SparseClasses;

/// The sparse patch-embedding input of one batch, grouped for the kernel.
///
/// Rows are `block·P² + offset`: blocks 0 and 1 are the obstacle and explored planes, block
/// `2 + s` is the `s`-th class of [`Self::used`].
#[derive(Debug, Clone, Default)]
pub struct PatchPlan {
    /// Tokens in the batch (B·n).
    pub tokens: usize,
    /// Patch area P².
    pub patch_area: usize,
    /// Class ids present in the batch, sorted.
    pub used: Vec<u32>,
    tok_ptr: Vec<usize>,
    tok_row: Vec<u32>,
    tok_val: Vec<f32>,
    uni_ptr: Vec<usize>,
    uni_block: Vec<u32>,
    row_ptr: Vec<usize>,
    row_tok: Vec<u32>,
    row_val: Vec<f32>,
}

impl PatchPlan {
    /// Groups a batch: `planes [B, 2, M, M]` (obstacle, explored) and the class entries.
    pub fn new(planes: &[f32], sparse: &SparseClasses, batch: usize, m: usize, p: usize) -> Self {
        let pp = p * p;
        let g = m / p;
        let n = g * g;
        let tokens = batch * n;
        let mut used: Vec<u32> = sparse.class.clone();
        used.sort_unstable();
        used.dedup();
        let mut slot = vec![0u32; used.last().map_or(0, |&c| c as usize + 1)];
        for (i, &c) in used.iter().enumerate() {
            slot[c as usize] = i as u32;
        }
        // Every entry as (token, row, value), counting-sorted by token.
        let mut count = vec![0usize; tokens + 1];
        let structural = |f: &mut dyn FnMut(usize, u32, f32)| {
            for b in 0..batch {
                for ch in 0..2 {
                    let plane = &planes[(b * 2 + ch) * m * m..(b * 2 + ch + 1) * m * m];
                    for (px, &v) in plane.iter().enumerate() {
                        if v != 0.0 {
                            let (r, c) = (px / m, px % m);
                            f(b * n + (r / p) * g + c / p, (ch * pp + (r % p) * p + c % p) as u32, v);
                        }
                    }
                }
            }
        };
        structural(&mut |t, _, _| count[t + 1] += 1);
        for &t in &sparse.token {
            count[t as usize + 1] += 1;
        }
        for i in 0..tokens {
            count[i + 1] += count[i];
        }
        let total = count[tokens];
        let mut fill = count.clone();
        let mut rows = vec![0u32; total];
        let mut vals = vec![0f32; total];
        structural(&mut |t, r, v| {
            rows[fill[t]] = r;
            vals[fill[t]] = v;
            fill[t] += 1;
        });
        for i in 0..sparse.len() {
            let t = sparse.token[i] as usize;
            rows[fill[t]] = (2 + slot[sparse.class[i] as usize]) * pp as u32 + sparse.offset[i];
            vals[fill[t]] = sparse.value[i];
            fill[t] += 1;
        }
        // Per token: sort by row, split off blocks covered uniformly with weight 1.
        let mut plan = PatchPlan { tokens, patch_area: pp, used, ..Default::default() };
        plan.tok_ptr.push(0);
        plan.uni_ptr.push(0);
        let mut order: Vec<(u32, f32)> = Vec::new();
        for t in 0..tokens {
            order.clear();
            order.extend(rows[count[t]..count[t + 1]].iter().copied().zip(vals[count[t]..count[t + 1]].iter().copied()));
            order.sort_unstable_by_key(|e| e.0);
            let mut i = 0;
            while i < order.len() {
                let block = order[i].0 / pp as u32;
                let mut j = i;
                while j < order.len() && order[j].0 / pp as u32 == block {
                    j += 1;
                }
                let group = &order[i..j];
                if group.len() == pp && group.iter().all(|e| e.1 == 1.0) {
                    plan.uni_block.push(block);
                } else {
                    plan.tok_row.extend(group.iter().map(|e| e.0));
                    plan.tok_val.extend(group.iter().map(|e| e.1));
                }
                i = j;
            }
            plan.tok_ptr.push(plan.tok_row.len());
            plan.uni_ptr.push(plan.uni_block.len());
        }
        // The transpose (by row) of the non-uniform entries, for the backward scatter.
        let n_rows = plan.blocks() * pp;
        let mut rc = vec![0usize; n_rows + 1];
        for &r in &plan.tok_row {
            rc[r as usize + 1] += 1;
        }
        for i in 0..n_rows {
            rc[i + 1] += rc[i];
        }
        let mut fill = rc.clone();
        plan.row_tok = vec![0; plan.tok_row.len()];
        plan.row_val = vec![0.0; plan.tok_row.len()];
        for t in 0..tokens {
            for e in plan.tok_ptr[t]..plan.tok_ptr[t + 1] {
                let r = plan.tok_row[e] as usize;
                plan.row_tok[fill[r]] = t as u32;
                plan.row_val[fill[r]] = plan.tok_val[e];
                fill[r] += 1;
            }
        }
        plan.row_ptr = rc;
        plan
    }

    /// Row blocks: obstacle, explored, then one per used class.
    pub fn blocks(&self) -> usize {
        2 + self.used.len()
    }

    /// (entries summed row by row, patches added as one precomputed row sum).
    pub fn counts(&self) -> (usize, usize) {
        (self.tok_row.len(), self.uni_block.len())
    }
}

/// AdamW settings (burn's and PyTorch's update; β = (0.9, 0.999)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamW {
    pub weight_decay: f32,
    pub epsilon: f32,
    pub beta_1: f32,
    pub beta_2: f32,
    /// Clip the gradient's L2 norm to this (burn's `GradientClipping::Norm`, per tensor).
    pub clip_norm: Option<f32>,
}

impl AdamW {
    pub fn new(weight_decay: f32, epsilon: f32, clip_norm: Option<f32>) -> Self {
        AdamW { weight_decay, epsilon, beta_1: 0.9, beta_2: 0.999, clip_norm }
    }
}

/// The patch-embedding weight `[C + 2, P², D]` with its AdamW moments, trained on the host.
#[derive(Debug, Clone)]
pub struct PatchKernel {
    /// Channels C + 2.
    pub cin: usize,
    pub patch_area: usize,
    pub dim: usize,
    pub weight: Vec<f32>,
    pub moment_1: Vec<f32>,
    pub moment_2: Vec<f32>,
    /// AdamW steps taken.
    pub time: i32,
    grad: Vec<f32>,
    scratch: KernelScratch,
}

/// Per-call buffers of [`PatchKernel::forward_with`] (one per thread for parallel inference).
#[derive(Debug, Clone, Default)]
pub struct KernelScratch {
    folded: Vec<f32>,
    sums: Vec<f32>,
    table_used: Vec<f32>,
}

/// `dst += a·src`, vectorised for the CPU it runs on.
#[inline]
fn axpy(a: f32, src: &[f32], dst: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports the features the function is compiled for.
            unsafe { axpy_avx2(a, src, dst) };
            return;
        }
    }
    axpy_plain(a, src, dst);
}

#[inline(always)]
fn axpy_plain(a: f32, src: &[f32], dst: &mut [f32]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d += a * s;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn axpy_avx2(a: f32, src: &[f32], dst: &mut [f32]) {
    axpy_plain(a, src, dst);
}

/// Row-major `dst [m, n] = lhs [m, k] · rhs [k, n]`, where `lhs` may be given transposed.
/// The patch kernel's products have a small `lhs` (the used classes' embeddings) and a very
/// wide `rhs` (`n = P²·D`); [`wide::matmul`] streams such an `rhs` once through register tiles,
/// several times faster than the general GEMM on them. Other shapes go to the `gemm` crate.
fn matmul(dst: &mut [f32], lhs: &[f32], lhs_transposed: bool, rhs: &[f32], m: usize, k: usize, n: usize) {
    assert!(dst.len() >= m * n && lhs.len() >= m * k && rhs.len() >= k * n, "matmul operand sizes");
    if wide::matmul(dst, lhs, lhs_transposed, rhs, m, k, n) {
        return;
    }
    gemm_matmul(dst, lhs, lhs_transposed, rhs, m, k, n);
}

/// [`matmul`] through the `gemm` crate (the reference of the wide path).
fn gemm_matmul(dst: &mut [f32], lhs: &[f32], lhs_transposed: bool, rhs: &[f32], m: usize, k: usize, n: usize) {
    assert!(dst.len() >= m * n && lhs.len() >= m * k && rhs.len() >= k * n, "matmul operand sizes");
    let (lhs_cs, lhs_rs) = if lhs_transposed { (m as isize, 1) } else { (1, k as isize) };
    // SAFETY: the asserts above keep every access inside the slices.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            false,
            lhs.as_ptr(),
            lhs_cs,
            lhs_rs,
            rhs.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::Rayon(rayon::current_num_threads()),
        );
    }
}

mod wide {
    //! `dst [m, n] = lhs [m, k] · rhs [k, n]` for a small `lhs` and a wide `rhs` (`n` a multiple
    //! of 32): each panel of `rhs` (16 columns with AVX2, 32 with AVX-512) is read from memory
    //! once and multiplied by every 4-row block of `lhs` in registers (8 accumulators: 4 rows ×
    //! 2 vectors), panels spread over the rayon threads. [`matmul`] returns `false` where it does
    //! not apply (CPUs without AVX2 + FMA, other shapes), and the caller uses the general GEMM.

    use rayon::prelude::*;

    /// Rows per register tile.
    const ROWS: usize = 4;
    /// Columns per rayon task (a multiple of every panel width).
    const TASK_COLUMNS: usize = 1024;

    pub(super) fn matmul(dst: &mut [f32], lhs: &[f32], lhs_transposed: bool, rhs: &[f32], m: usize, k: usize, n: usize) -> bool {
        #[cfg(target_arch = "x86_64")]
        let avx512 = std::arch::is_x86_feature_detected!("avx512f");
        #[cfg(not(target_arch = "x86_64"))]
        let avx512 = false;
        matmul_isa(dst, lhs, lhs_transposed, rhs, m, k, n, avx512)
    }

    /// [`matmul`] with AVX-512 (if the CPU has it) or AVX2 + FMA (if it has those).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn matmul_isa(dst: &mut [f32], lhs: &[f32], lhs_transposed: bool, rhs: &[f32], m: usize, k: usize, n: usize, avx512: bool) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            let supported =
                if avx512 { std::arch::is_x86_feature_detected!("avx512f") } else { std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") };
            if !n.is_multiple_of(32) || n < TASK_COLUMNS || m == 0 || k == 0 || !supported {
                return false;
            }
            // `lhs` as row blocks of ROWS, zero-padded, each stored k-major: a[block][kk][r]
            let blocks = m.div_ceil(ROWS);
            let mut a = vec![0f32; blocks * k * ROWS];
            for i in 0..m {
                for kk in 0..k {
                    let v = if lhs_transposed { lhs[kk * m + i] } else { lhs[i * k + kk] };
                    a[((i / ROWS) * k + kk) * ROWS + i % ROWS] = v;
                }
            }
            let dst = &mut dst[..m * n];
            // Each task owns a range of columns of every row of dst: hand out the raw pointer.
            let dst_ptr = dst.as_mut_ptr() as usize;
            (0..n.div_ceil(TASK_COLUMNS)).into_par_iter().for_each(|t| {
                let (c0, c1) = (t * TASK_COLUMNS, ((t + 1) * TASK_COLUMNS).min(n));
                // SAFETY: the CPU has the features of the function called (checked above); tasks
                // write disjoint column ranges [c0, c1) of dst, whose m·n elements it holds.
                unsafe { if avx512 { panels_avx512(dst_ptr as *mut f32, &a, rhs, m, k, n, c0, c1) } else { panels_avx2(dst_ptr as *mut f32, &a, rhs, m, k, n, c0, c1) } };
            });
            true
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = (dst, lhs, lhs_transposed, rhs, m, k, n, avx512);
            false
        }
    }

    /// `unsafe fn $name(dst, a, rhs, m, k, n, c0, c1)`: columns `c0..c1` (multiples of the
    /// panel) of `dst [m, n]` from the packed `a` and `rhs`, for one vector width.
    macro_rules! panels {
        ($name:ident, $features:literal, $lanes:literal, $zero:ident, $load:ident, $set1:ident, $fma:ident, $store:ident) => {
            #[cfg(target_arch = "x86_64")]
            #[target_feature(enable = $features)]
            #[allow(clippy::too_many_arguments)]
            unsafe fn $name(dst: *mut f32, a: &[f32], rhs: &[f32], m: usize, k: usize, n: usize, c0: usize, c1: usize) {
                use std::arch::x86_64::*;
                const PANEL: usize = 2 * $lanes;
                let blocks = m.div_ceil(ROWS);
                assert!(a.len() >= blocks * k * ROWS && rhs.len() >= k * n, "wide matmul operand sizes");
                // Panels are copied to a contiguous buffer first: rhs rows are n floats apart,
                // and with n a power of two (P²·D) every row of a panel maps to the same cache
                // set, so reading a panel in place evicts itself from L1 and L2 for every row
                // block. The copy goes through the task's columns of rhs, read once row by row
                // (runs of up to 4 KB, one TLB miss per row) into `slab`, held in L2.
                let w = c1 - c0;
                let mut slab = Vec::with_capacity(k * w);
                for kk in 0..k {
                    slab.extend_from_slice(&rhs[kk * n + c0..kk * n + c1]);
                }
                let mut packed = vec![0f32; k * PANEL];
                let (pa, pb) = (a.as_ptr(), packed.as_ptr());
                let mut c = c0;
                while c + PANEL <= c1 {
                    let o = c - c0;
                    for (kk, row) in packed.chunks_exact_mut(PANEL).enumerate() {
                        row.copy_from_slice(&slab[kk * w + o..kk * w + o + PANEL]);
                    }
                    for blk in 0..blocks {
                        // SAFETY: the packed panel has k·PANEL values; a's block blk has k·ROWS
                        // values; row i < m, columns c..c + PANEL ≤ n of dst.
                        unsafe {
                            let z = $zero();
                            let (mut s00, mut s01, mut s10, mut s11, mut s20, mut s21, mut s30, mut s31) = (z, z, z, z, z, z, z, z);
                            let (mut bp, mut ap) = (pb, pa.wrapping_add(blk * k * ROWS));
                            for _ in 0..k {
                                let (b0, b1) = ($load(bp), $load(bp.wrapping_add($lanes)));
                                let a0 = $set1(*ap);
                                s00 = $fma(a0, b0, s00);
                                s01 = $fma(a0, b1, s01);
                                let a1 = $set1(*ap.wrapping_add(1));
                                s10 = $fma(a1, b0, s10);
                                s11 = $fma(a1, b1, s11);
                                let a2 = $set1(*ap.wrapping_add(2));
                                s20 = $fma(a2, b0, s20);
                                s21 = $fma(a2, b1, s21);
                                let a3 = $set1(*ap.wrapping_add(3));
                                s30 = $fma(a3, b0, s30);
                                s31 = $fma(a3, b1, s31);
                                bp = bp.wrapping_add(PANEL);
                                ap = ap.wrapping_add(ROWS);
                            }
                            for (r, (lo, hi)) in [(s00, s01), (s10, s11), (s20, s21), (s30, s31)].into_iter().enumerate() {
                                let i = blk * ROWS + r;
                                if i < m {
                                    let d = dst.add(i * n + c);
                                    $store(d, lo);
                                    $store(d.add($lanes), hi);
                                }
                            }
                        }
                    }
                    c += PANEL;
                }
            }
        };
    }

    panels!(panels_avx2, "avx2,fma", 8, _mm256_setzero_ps, _mm256_loadu_ps, _mm256_set1_ps, _mm256_fmadd_ps, _mm256_storeu_ps);
    panels!(panels_avx512, "avx512f", 16, _mm512_setzero_ps, _mm512_loadu_ps, _mm512_set1_ps, _mm512_fmadd_ps, _mm512_storeu_ps);
}

impl PatchKernel {
    /// A kernel holding `weight [cin, patch_area, dim]` with fresh AdamW state.
    pub fn new(weight: Vec<f32>, cin: usize, patch_area: usize, dim: usize) -> Self {
        assert_eq!(weight.len(), cin * patch_area * dim, "patch weight size");
        let len = weight.len();
        PatchKernel { cin, patch_area, dim, weight, moment_1: vec![0.0; len], moment_2: vec![0.0; len], time: 0, grad: Vec::new(), scratch: KernelScratch::default() }
    }

    /// A kernel for inference only (no optimizer state).
    pub fn inference(weight: Vec<f32>, cin: usize, patch_area: usize, dim: usize) -> Self {
        assert_eq!(weight.len(), cin * patch_area * dim, "patch weight size");
        PatchKernel { cin, patch_area, dim, weight, moment_1: Vec::new(), moment_2: Vec::new(), time: 0, grad: Vec::new(), scratch: KernelScratch::default() }
    }

    fn embed_dim(&self) -> usize {
        self.cin - 2
    }

    /// Token embeddings without bias, `[n, D]` row-major, of one dense input `x`
    /// `[cin, S, S]` (a language or vision map; S a multiple of P, n = (S / P)²): the stride-P
    /// convolution as GEMMs over groups of input channels, `tokens += X_g · W_g` with `X_g`
    /// `[n, G·P²]` the group's patches gathered once and `W_g [G·P², D]` its weight rows.
    pub fn forward_dense(&self, x: &[f32], side: usize, p: usize) -> Vec<f32> {
        const GROUP: usize = 32;
        let (cin, pp, d) = (self.cin, self.patch_area, self.dim);
        assert!(p * p == pp && p > 0 && side % p == 0 && x.len() == cin * side * side, "dense patch input [cin, S, S] with S a multiple of P");
        let g = side / p;
        let n = g * g;
        let mut out = vec![0f32; n * d];
        let mut patches = vec![0f32; n * GROUP * pp];
        for c0 in (0..cin).step_by(GROUP) {
            let group = GROUP.min(cin - c0);
            let k = group * pp;
            for c in 0..group {
                let plane = &x[(c0 + c) * side * side..(c0 + c + 1) * side * side];
                for i in 0..g {
                    for j in 0..g {
                        for a in 0..p {
                            let at = (i * g + j) * k + c * pp + a * p;
                            patches[at..at + p].copy_from_slice(&plane[(i * p + a) * side + j * p..][..p]);
                        }
                    }
                }
            }
            let w = &self.weight[c0 * pp * d..(c0 + group) * pp * d];
            // SAFETY: `out` is [n, d], `patches` holds [n, k], `w` [k, d], all row-major and in
            // bounds.
            unsafe {
                gemm::gemm(
                    n,
                    d,
                    k,
                    out.as_mut_ptr(),
                    1,
                    d as isize,
                    true,
                    patches.as_ptr(),
                    1,
                    k as isize,
                    w.as_ptr(),
                    1,
                    d as isize,
                    1.0,
                    1.0,
                    false,
                    false,
                    false,
                    gemm::Parallelism::Rayon(rayon::current_num_threads()),
                );
            }
        }
        out
    }

    /// Weight row `row` of the plan's row space (structural rows from the weight itself,
    /// class rows from the folded table).
    #[inline]
    fn row<'a>(weight: &'a [f32], folded: &'a [f32], row: usize, pp: usize, d: usize) -> &'a [f32] {
        if row < 2 * pp { &weight[row * d..(row + 1) * d] } else { &folded[(row - 2 * pp) * d..(row - 2 * pp + 1) * d] }
    }

    /// Token embeddings without bias, `[B·n, D]` row-major. `table [K, C]` holds the class
    /// embeddings indexed by class id.
    pub fn forward(&mut self, plan: &PatchPlan, table: &[f32], tokens: &mut Vec<f32>) {
        let mut scratch = std::mem::take(&mut self.scratch);
        self.forward_with(plan, table, tokens, &mut scratch);
        self.scratch = scratch;
    }

    /// [`Self::forward`] with caller-owned buffers (shared kernel, several threads).
    pub fn forward_with(&self, plan: &PatchPlan, table: &[f32], tokens: &mut Vec<f32>, scratch: &mut KernelScratch) {
        let c = self.embed_dim();
        assert_eq!(plan.patch_area, self.patch_area, "plan built for another patch size");
        scratch.table_used.clear();
        for &cls in &plan.used {
            scratch.table_used.extend_from_slice(&table[cls as usize * c..(cls as usize + 1) * c]);
        }
        {
            let _t = super::profile::span("patch.fold");
            self.fold_into(&scratch.table_used, &mut scratch.folded);
        }
        let _t = super::profile::span("patch.gather");
        self.accumulate(plan, tokens, scratch);
    }

    /// The class table folded into the weights for every class, `[K, P², D]`: `W'[k] = E[k]·W`.
    /// Fixed weights and table (inference) fold once, then [`Self::forward_prefolded`] skips the
    /// per-call fold (the `K_used × C × P²·D` matmul that dominates a single-map forward).
    pub fn fold_all(&self, table: &[f32]) -> Vec<f32> {
        let mut folded = Vec::new();
        self.fold_into(table, &mut folded);
        folded
    }

    /// `out [K, P², D] = table [K, C] · W` over the class rows of the weights.
    fn fold_into(&self, table: &[f32], out: &mut Vec<f32>) {
        let (pp, d, c) = (self.patch_area, self.dim, self.embed_dim());
        assert_eq!(table.len() % c, 0, "the class table holds whole {c}-d rows (langmap::class_table builds it so)");
        let k = table.len() / c;
        out.resize(k * pp * d, 0.0);
        if k > 0 {
            matmul(out, table, false, &self.weight[2 * pp * d..], k, c, pp * d);
        }
    }

    /// [`Self::forward_with`] from [`Self::fold_all`]'s output (same weights and table).
    pub fn forward_prefolded(&self, plan: &PatchPlan, folded_all: &[f32], tokens: &mut Vec<f32>, scratch: &mut KernelScratch) {
        let block = self.patch_area * self.dim;
        assert_eq!(plan.patch_area, self.patch_area, "plan built for another patch size");
        scratch.folded.clear();
        for &cls in &plan.used {
            scratch.folded.extend_from_slice(&folded_all[cls as usize * block..(cls as usize + 1) * block]);
        }
        self.accumulate(plan, tokens, scratch);
    }

    /// Tokens from the plan and `scratch.folded` (the used classes' folded rows).
    fn accumulate(&self, plan: &PatchPlan, tokens: &mut Vec<f32>, scratch: &mut KernelScratch) {
        let (pp, d) = (self.patch_area, self.dim);
        let (weight, folded) = (&self.weight, &scratch.folded);
        scratch.sums.resize(plan.blocks() * d, 0.0);
        scratch.sums.par_chunks_mut(d).enumerate().for_each(|(block, s)| {
            s.fill(0.0);
            for o in 0..pp {
                axpy(1.0, Self::row(weight, folded, block * pp + o, pp, d), s);
            }
        });
        let sums = &scratch.sums;
        tokens.resize(plan.tokens * d, 0.0);
        tokens.par_chunks_mut(d).enumerate().for_each(|(t, dst)| {
            dst.fill(0.0);
            for &block in &plan.uni_block[plan.uni_ptr[t]..plan.uni_ptr[t + 1]] {
                axpy(1.0, &sums[block as usize * d..(block as usize + 1) * d], dst);
            }
            for e in plan.tok_ptr[t]..plan.tok_ptr[t + 1] {
                axpy(plan.tok_val[e], Self::row(weight, folded, plan.tok_row[e] as usize, pp, d), dst);
            }
        });
    }

    /// The weight gradient for the token gradient `dtok [B·n, D]` of the last [`Self::forward`]
    /// (same plan), into the kernel's gradient buffer; returns it.
    pub fn backward(&mut self, plan: &PatchPlan, dtok: &[f32]) -> &[f32] {
        let scatter_time = super::profile::span("patch.bwd.scatter");
        let (pp, d, c) = (self.patch_area, self.dim, self.embed_dim());
        let k = plan.used.len();
        assert_eq!(dtok.len(), plan.tokens * d, "token gradient size");
        // Uniform patches: one gradient row per block, spread over its P² rows below.
        let mut uniform = vec![0f32; plan.blocks() * d];
        for t in 0..plan.tokens {
            for &block in &plan.uni_block[plan.uni_ptr[t]..plan.uni_ptr[t + 1]] {
                axpy(1.0, &dtok[t * d..(t + 1) * d], &mut uniform[block as usize * d..(block as usize + 1) * d]);
            }
        }
        self.grad.resize(self.weight.len(), 0.0);
        // Row gradients: structural rows straight into ∂W, class rows into the folded buffer.
        let scatter = |row: usize, g: &mut [f32]| {
            g.copy_from_slice(&uniform[(row / pp) * d..(row / pp + 1) * d]);
            for e in plan.row_ptr[row]..plan.row_ptr[row + 1] {
                let t = plan.row_tok[e] as usize;
                axpy(plan.row_val[e], &dtok[t * d..(t + 1) * d], g);
            }
        };
        self.grad[..2 * pp * d].par_chunks_mut(d).enumerate().for_each(|(r, g)| scatter(r, g));
        let scratch = &mut self.scratch;
        scratch.folded.resize(k * pp * d, 0.0);
        scratch.folded.par_chunks_mut(d).enumerate().for_each(|(r, g)| scatter(2 * pp + r, g));
        drop(scatter_time);
        let _t = super::profile::span("patch.bwd.gemm");
        // ∂W_classes = Eᵀ·G: every class row of W gets gradient, not only the used ones.
        let gc = &mut self.grad[2 * pp * d..];
        if k > 0 {
            matmul(gc, &scratch.table_used, true, &scratch.folded, c, k, pp * d);
        } else {
            gc.fill(0.0);
        }
        &self.grad
    }

    /// One AdamW step with the gradient of the last [`Self::backward`].
    pub fn step(&mut self, lr: f64, opt: &AdamW) {
        let _t = super::profile::span("adamw.patch");
        assert_eq!(self.grad.len(), self.weight.len(), "step before backward");
        let scale = match opt.clip_norm {
            Some(max) => {
                let norm = self.grad.par_chunks(1 << 16).map(|g| g.iter().map(|x| (*x as f64) * (*x as f64)).sum::<f64>()).sum::<f64>().sqrt() as f32;
                (max / (norm + f32::MIN_POSITIVE)).min(1.0)
            }
            None => 1.0,
        };
        self.time += 1;
        let (b1, b2, eps) = (opt.beta_1, opt.beta_2, opt.epsilon);
        let bc1 = 1.0 - b1.powi(self.time);
        let bc2 = 1.0 - b2.powi(self.time);
        let decay = (1.0 - lr * opt.weight_decay as f64) as f32;
        let lr = lr as f32;
        const CHUNK: usize = 1 << 14;
        self.weight.par_chunks_mut(CHUNK).zip(self.moment_1.par_chunks_mut(CHUNK)).zip(self.moment_2.par_chunks_mut(CHUNK)).zip(self.grad.par_chunks(CHUNK)).for_each(
            |(((w, m1), m2), g)| {
                for i in 0..w.len() {
                    let g = g[i] * scale;
                    m1[i] = m1[i] * b1 + g * (1.0 - b1);
                    m2[i] = m2[i] * b2 + g * g * (1.0 - b2);
                    let delta = (m1[i] / bc1) / ((m2[i] / bc2).sqrt() + eps);
                    w[i] = w[i] * decay - delta * lr;
                }
            },
        );
    }
}

#[cfg(test)]
mod wide_tests {
    use super::*;

    /// The wide path equals the general GEMM, plain and transposed `lhs`, with a row count
    /// that is not a multiple of the register tile and a column count that is not a multiple
    /// of the task width; each instruction set the CPU has (the others are skipped visibly,
    /// [`crate::model::host::simd_available`]), and the path takes every one of these shapes.
    #[test]
    fn the_wide_matmul_equals_the_general_gemm() {
        let k = 37usize;
        let isas: Vec<bool> = [(false, "avx2"), (true, "avx512f")].into_iter().filter(|&(_, f)| crate::model::host::simd_available(f)).map(|(avx512, _)| avx512).collect();
        // whole 1024-column tasks, and a last task of 96 columns
        for (m, n) in [(1usize, 32 * 64 * 3), (5, 32 * 64 * 3), (8, 32 * 64 * 3), (5, 1024 + 96)] {
            let lhs: Vec<f32> = (0..m * k).map(|i| ((i * 31 % 17) as f32 - 8.0) / 9.0).collect();
            let rhs: Vec<f32> = (0..k * n).map(|i| ((i * 13 % 11) as f32 - 5.0) / 7.0).collect();
            for &avx512 in &isas {
                for transposed in [false, true] {
                    let (mut fast, mut reference) = (vec![f32::NAN; m * n], vec![0f32; m * n]);
                    assert!(wide::matmul_isa(&mut fast, &lhs, transposed, &rhs, m, k, n, avx512), "m {m}, n {n}, AVX-512 {avx512}: the wide path declined");
                    gemm_matmul(&mut reference, &lhs, transposed, &rhs, m, k, n);
                    // NaN-keeping: `fast` starts as NaN, so an element the path leaves unwritten fails
                    let d = crate::model::host::max_abs_diff(&fast, &reference);
                    assert!(d < 1e-4, "m {m}, n {n}, transposed {transposed}, AVX-512 {avx512}: max |Δ| {d}");
                }
            }
        }
        // shapes the wide path does not take go to the general GEMM
        let mut dst = vec![0f32; 5 * 1000];
        for avx512 in [false, true] {
            assert!(!wide::matmul_isa(&mut dst, &[0.5; 5 * 3], false, &[1.0; 3 * 1000], 5, 3, 1000, avx512), "1000 columns: not a multiple of 32");
        }
    }
}
