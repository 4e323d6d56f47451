//! AVX2 + FMA bodies of [`super::Prims`]. Every function here is compiled for AVX2 + FMA:
//! call it only on a CPU that has them, from code compiled for them (so that it inlines).
//! Those that take slices are `unsafe` for their raw-pointer loops as well.

use std::arch::x86_64::*;

#[target_feature(enable = "avx2,fma")]
#[inline]
pub fn hsum(v: __m256) -> f32 {
    let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
    _mm_cvtss_f32(_mm_add_ss(s, _mm_shuffle_ps::<1>(s, s)))
}

#[target_feature(enable = "avx2,fma")]
#[inline]
pub fn hmax(v: __m256) -> f32 {
    let s = _mm_max_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let s = _mm_max_ps(s, _mm_movehl_ps(s, s));
    _mm_cvtss_f32(_mm_max_ss(s, _mm_shuffle_ps::<1>(s, s)))
}

/// [`super::exp_neg`] on eight lanes.
#[target_feature(enable = "avx2,fma")]
#[inline]
pub fn exp_neg(x: __m256) -> __m256 {
    let x = _mm256_max_ps(x, _mm256_set1_ps(-87.0));
    let magic = _mm256_set1_ps(super::EXP_MAGIC);
    let t = _mm256_fmadd_ps(x, _mm256_set1_ps(std::f32::consts::LOG2_E), magic);
    let k = _mm256_sub_ps(t, magic);
    let r = _mm256_fmadd_ps(k, _mm256_set1_ps(-super::LN2_HI), x);
    let r = _mm256_fmadd_ps(k, _mm256_set1_ps(-super::LN2_LO), r);
    let c = super::EXP_POLY;
    let mut p = _mm256_fmadd_ps(_mm256_set1_ps(c[0]), r, _mm256_set1_ps(c[1]));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c[2]));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c[3]));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c[4]));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c[5]));
    p = _mm256_fmadd_ps(p, r, _mm256_set1_ps(c[6]));
    let ki = _mm256_sub_epi32(_mm256_castps_si256(t), _mm256_castps_si256(magic));
    let pow = _mm256_slli_epi32::<23>(_mm256_add_epi32(ki, _mm256_set1_epi32(127)));
    _mm256_mul_ps(p, _mm256_castsi256_ps(pow))
}

#[target_feature(enable = "avx2,fma")]
#[inline]
pub fn fmix32(h: __m256i) -> __m256i {
    let h = _mm256_xor_si256(h, _mm256_srli_epi32::<16>(h));
    let h = _mm256_mullo_epi32(h, _mm256_set1_epi32(0x85EB_CA6Bu32 as i32));
    let h = _mm256_xor_si256(h, _mm256_srli_epi32::<13>(h));
    let h = _mm256_mullo_epi32(h, _mm256_set1_epi32(0xC2B2_AE35u32 as i32));
    _mm256_xor_si256(h, _mm256_srli_epi32::<16>(h))
}

#[target_feature(enable = "avx2,fma")]
#[inline]
pub unsafe fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut i = 0;
    // SAFETY: loads stay below n; AVX2/FMA are present (see the module).
    let mut sum = unsafe {
        let (mut a0, mut a1, mut a2, mut a3) = (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
        while i + 32 <= n {
            a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), _mm256_loadu_ps(pb.add(i)), a0);
            a1 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 8)), _mm256_loadu_ps(pb.add(i + 8)), a1);
            a2 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 16)), _mm256_loadu_ps(pb.add(i + 16)), a2);
            a3 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i + 24)), _mm256_loadu_ps(pb.add(i + 24)), a3);
            i += 32;
        }
        while i + 8 <= n {
            a0 = _mm256_fmadd_ps(_mm256_loadu_ps(pa.add(i)), _mm256_loadu_ps(pb.add(i)), a0);
            i += 8;
        }
        hsum(_mm256_add_ps(_mm256_add_ps(a0, a1), _mm256_add_ps(a2, a3)))
    };
    for k in i..n {
        sum += a[k] * b[k];
    }
    sum
}

#[target_feature(enable = "avx2,fma")]
#[inline]
pub unsafe fn max(x: &[f32]) -> f32 {
    let n = x.len();
    let mut i = 0;
    // SAFETY: as in `dot`.
    let mut m = unsafe {
        let px = x.as_ptr();
        let (mut m0, mut m1) = (_mm256_set1_ps(f32::NEG_INFINITY), _mm256_set1_ps(f32::NEG_INFINITY));
        while i + 16 <= n {
            m0 = _mm256_max_ps(m0, _mm256_loadu_ps(px.add(i)));
            m1 = _mm256_max_ps(m1, _mm256_loadu_ps(px.add(i + 8)));
            i += 16;
        }
        while i + 8 <= n {
            m0 = _mm256_max_ps(m0, _mm256_loadu_ps(px.add(i)));
            i += 8;
        }
        hmax(_mm256_max_ps(m0, m1))
    };
    for &v in &x[i..] {
        m = m.max(v);
    }
    m
}

#[target_feature(enable = "avx2,fma")]
#[inline]
pub unsafe fn exp_sum(x: &mut [f32], shift: f32) -> f32 {
    let n = x.len();
    let mut i = 0;
    // SAFETY: as in `dot`.
    let mut sum = unsafe {
        let px = x.as_mut_ptr();
        let (vs, mut acc0, mut acc1) = (_mm256_set1_ps(shift), _mm256_setzero_ps(), _mm256_setzero_ps());
        while i + 16 <= n {
            let e0 = exp_neg(_mm256_sub_ps(_mm256_loadu_ps(px.add(i)), vs));
            let e1 = exp_neg(_mm256_sub_ps(_mm256_loadu_ps(px.add(i + 8)), vs));
            _mm256_storeu_ps(px.add(i), e0);
            _mm256_storeu_ps(px.add(i + 8), e1);
            acc0 = _mm256_add_ps(acc0, e0);
            acc1 = _mm256_add_ps(acc1, e1);
            i += 16;
        }
        while i + 8 <= n {
            let e = exp_neg(_mm256_sub_ps(_mm256_loadu_ps(px.add(i)), vs));
            _mm256_storeu_ps(px.add(i), e);
            acc0 = _mm256_add_ps(acc0, e);
            i += 8;
        }
        hsum(_mm256_add_ps(acc0, acc1))
    };
    for v in &mut x[i..] {
        *v = super::exp_neg(*v - shift);
        sum += *v;
    }
    sum
}

#[target_feature(enable = "avx2,fma")]
#[inline]
pub unsafe fn keep_mul(x: &mut [f32], row: u64, threshold: u32, scale: f32) {
    let n = x.len();
    let mut i = 0;
    // SAFETY: as in `dot`.
    unsafe {
        let (lo, hi) = (_mm256_set1_epi32(row as u32 as i32), _mm256_set1_epi32((row >> 32) as u32 as i32));
        let (golden, thr, vscale) = (_mm256_set1_epi32(0x9E37_79B9u32 as i32), _mm256_set1_epi32(threshold as i32), _mm256_set1_ps(scale));
        let mut j = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        while i + 8 <= n {
            let h = fmix32(_mm256_xor_si256(lo, fmix32(_mm256_xor_si256(_mm256_mullo_epi32(j, golden), hi))));
            // h ≥ threshold (unsigned) ⇔ max(h, threshold) = h
            let kept = _mm256_castsi256_ps(_mm256_cmpeq_epi32(_mm256_max_epu32(h, thr), h));
            let px = x.as_mut_ptr().add(i);
            _mm256_storeu_ps(px, _mm256_mul_ps(_mm256_loadu_ps(px), _mm256_and_ps(kept, vscale)));
            j = _mm256_add_epi32(j, _mm256_set1_epi32(8));
            i += 8;
        }
    }
    for (k, v) in x.iter_mut().enumerate().skip(i) {
        *v *= super::keep(row, k, threshold, scale);
    }
}

/// [`super::Prims::mul_t`]: four query rows × 8 keys per step, in registers. (Pointer
/// arithmetic in the loops: no index or overflow checks in the hot path.)
#[target_feature(enable = "avx2,fma")]
#[inline]
pub unsafe fn mul_t(x: &[f32], hd: usize, mt: &[f32], n: usize, out: &mut [f32]) {
    assert!(x.len() >= super::QB * hd && mt.len() >= hd * n && out.len() >= super::QB * n, "mul_t operand sizes");
    let (px, pm, po) = (x.as_ptr(), mt.as_ptr(), out.as_mut_ptr());
    let mut j = 0;
    // SAFETY: every pointer stays inside its slice: e < hd, r < QB, j + 8 ≤ n.
    unsafe {
        while j + 8 <= n {
            let (mut a0, mut a1, mut a2, mut a3) = (_mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps(), _mm256_setzero_ps());
            let (mut kp, mut xp) = (pm.add(j), px);
            for _ in 0..hd {
                let k = _mm256_loadu_ps(kp);
                a0 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*xp), k, a0);
                a1 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*xp.add(hd)), k, a1);
                a2 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*xp.add(2 * hd)), k, a2);
                a3 = _mm256_fmadd_ps(_mm256_broadcast_ss(&*xp.add(3 * hd)), k, a3);
                kp = kp.add(n);
                xp = xp.add(1);
            }
            let o = po.add(j);
            _mm256_storeu_ps(o, a0);
            _mm256_storeu_ps(o.add(n), a1);
            _mm256_storeu_ps(o.add(2 * n), a2);
            _mm256_storeu_ps(o.add(3 * n), a3);
            j += 8;
        }
    }
    for jj in j..n {
        for r in 0..super::QB {
            out[r * n + jj] = (0..hd).map(|e| x[r * hd + e] * mt[e * n + jj]).sum();
        }
    }
}

/// [`super::Prims::dots_t`]: eight of the `hd` rows per pass over `row`.
#[target_feature(enable = "avx2,fma")]
#[inline]
pub unsafe fn dots_t(row: &[f32], mt: &[f32], hd: usize, out: &mut [f32]) {
    let n = row.len();
    assert!(mt.len() >= hd * n && out.len() >= hd, "dots_t operand sizes");
    let (pr, pm) = (row.as_ptr(), mt.as_ptr());
    let mut e0 = 0;
    while e0 + 8 <= hd {
        let mut j = 0;
        // SAFETY: rows e0..e0 + 8 ≤ hd of `mt`, columns j + 8 ≤ n.
        let acc = unsafe {
            let b = pm.add(e0 * n);
            let z = _mm256_setzero_ps();
            let (mut a0, mut a1, mut a2, mut a3, mut a4, mut a5, mut a6, mut a7) = (z, z, z, z, z, z, z, z);
            while j + 8 <= n {
                let p = _mm256_loadu_ps(pr.add(j));
                let m = b.add(j);
                a0 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m), a0);
                a1 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m.add(n)), a1);
                a2 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m.add(2 * n)), a2);
                a3 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m.add(3 * n)), a3);
                a4 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m.add(4 * n)), a4);
                a5 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m.add(5 * n)), a5);
                a6 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m.add(6 * n)), a6);
                a7 = _mm256_fmadd_ps(p, _mm256_loadu_ps(m.add(7 * n)), a7);
                j += 8;
            }
            [a0, a1, a2, a3, a4, a5, a6, a7]
        };
        for (k, a) in acc.iter().enumerate() {
            let e = e0 + k;
            out[e] = hsum(*a) + (j..n).map(|jj| row[jj] * mt[e * n + jj]).sum::<f32>();
        }
        e0 += 8;
    }
    for e in e0..hd {
        // SAFETY: this function runs with AVX2 + FMA, as `dot` needs.
        out[e] = unsafe { dot(row, &mt[e * n..(e + 1) * n]) };
    }
}

/// [`super::Prims::update_t`]: the four rows loaded once per 8 keys.
#[target_feature(enable = "avx2,fma")]
#[inline]
pub unsafe fn update_t(mt: &mut [f32], rows: &[f32], coef: &[f32], hd: usize, n: usize) {
    assert!(mt.len() >= hd * n && rows.len() >= super::QB * n && coef.len() >= super::QB * hd, "update_t operand sizes");
    let (pm, pr, pc) = (mt.as_mut_ptr(), rows.as_ptr(), coef.as_ptr());
    let mut j = 0;
    // SAFETY: j + 8 ≤ n; rows r < QB of `rows` and `coef`, e < hd of `mt`.
    unsafe {
        while j + 8 <= n {
            let r = pr.add(j);
            let (r0, r1, r2, r3) = (_mm256_loadu_ps(r), _mm256_loadu_ps(r.add(n)), _mm256_loadu_ps(r.add(2 * n)), _mm256_loadu_ps(r.add(3 * n)));
            let (mut p, mut c) = (pm.add(j), pc);
            for _ in 0..hd {
                let mut a = _mm256_loadu_ps(p);
                a = _mm256_fmadd_ps(r0, _mm256_broadcast_ss(&*c), a);
                a = _mm256_fmadd_ps(r1, _mm256_broadcast_ss(&*c.add(hd)), a);
                a = _mm256_fmadd_ps(r2, _mm256_broadcast_ss(&*c.add(2 * hd)), a);
                a = _mm256_fmadd_ps(r3, _mm256_broadcast_ss(&*c.add(3 * hd)), a);
                _mm256_storeu_ps(p, a);
                p = p.add(n);
                c = c.add(1);
            }
            j += 8;
        }
    }
    for jj in j..n {
        for e in 0..hd {
            mt[e * n + jj] += (0..super::QB).map(|r| rows[r * n + jj] * coef[r * hd + e]).sum::<f32>();
        }
    }
}
