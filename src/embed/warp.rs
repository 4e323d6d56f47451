//! Crops and rigid warps (rotation about the crop centre, flips) of class-weight maps
//! ([`ClassWeights`]) into model inputs: shared by training's augmentation (which samples the
//! warp, `train::data`) and the evaluation's predictor (the centre crop around the agent).

use crate::embed::langmap::ClassWeights;

/// The geometric part of an augmentation: output pixel → source map coordinates.
#[derive(Debug, Clone, Copy)]
pub struct Warp {
    pub crop: usize,
    /// Source coordinates of the crop centre (row, col).
    pub center: (f32, f32),
    pub angle: f32,
    pub flip_h: bool,
    pub flip_v: bool,
    /// Source pixels per output pixel (the model's `input_stride`; 1 = none).
    pub scale: f32,
}

impl Warp {
    /// Whether source pixel (row, col) lands inside the crop (the inverse of [`Self::source`]).
    /// For a test over many pixels, take [`Self::sources`] once instead.
    pub fn covers(&self, row: usize, col: usize) -> bool {
        self.sources().covers(row, col)
    }

    /// Source (row, col) in map pixels of the centre of output pixel (r, c). For a loop over the
    /// crop, take [`Self::sources`] once instead.
    #[inline]
    pub fn source(&self, r: usize, c: usize) -> (f32, f32) {
        self.sources().at(r, c)
    }

    /// [`Self::source`] with the rotation's sine and cosine taken once.
    pub fn sources(&self) -> Sources {
        let (sin, cos) = self.angle.sin_cos();
        Sources { side: self.crop as f32, half: self.crop as f32 / 2.0, scale: self.scale, flip_h: self.flip_h, flip_v: self.flip_v, sin, cos, center: self.center }
    }
}

/// A [`Warp`]'s output pixel ↔ source pixel maps with their trigonometry done
/// ([`Warp::sources`]); the same arithmetic as [`Warp::source`] and [`Warp::covers`] took per
/// call, so the same results to the bit.
#[derive(Debug, Clone, Copy)]
pub struct Sources {
    side: f32,
    half: f32,
    scale: f32,
    flip_h: bool,
    flip_v: bool,
    sin: f32,
    cos: f32,
    center: (f32, f32),
}

impl Sources {
    /// Source (row, col) in map pixels of the centre of output pixel (r, c).
    #[inline]
    pub fn at(&self, r: usize, c: usize) -> (f32, f32) {
        let mut y = (r as f32 + 0.5 - self.half) * self.scale;
        let mut x = (c as f32 + 0.5 - self.half) * self.scale;
        if self.flip_h {
            x = -x;
        }
        if self.flip_v {
            y = -y;
        }
        let (xr, yr) = (self.cos * x - self.sin * y, self.sin * x + self.cos * y);
        (self.center.0 + yr - 0.5, self.center.1 + xr - 0.5)
    }

    /// Whether source pixel (row, col) lands inside the crop (the inverse of [`Self::at`]).
    #[inline]
    pub fn covers(&self, row: usize, col: usize) -> bool {
        let (yr, xr) = ((row as f32 + 0.5 - self.center.0) / self.scale, (col as f32 + 0.5 - self.center.1) / self.scale);
        let (mut x, mut y) = (self.cos * xr + self.sin * yr, -self.sin * xr + self.cos * yr);
        if self.flip_h {
            x = -x;
        }
        if self.flip_v {
            y = -y;
        }
        let inside = |v: f32| (0.0..self.side).contains(&(v + self.half));
        inside(x) && inside(y)
    }
}

/// Per-cell index into sorted sparse entries.
fn offsets(entries: &[(u32, u16, f32)], n: usize) -> Vec<u32> {
    let mut off = vec![0u32; n + 1];
    for &(c, _, _) in entries {
        off[c as usize + 1] += 1;
    }
    for i in 0..n {
        off[i + 1] += off[i];
    }
    off
}

/// The four bilinear taps `(cell, weight)` of source point `(sy, sx)` (map pixels) on an
/// `m × m` map; a tap off the map, or of no weight, has weight 0 (and cell 0).
#[inline]
fn bilinear_taps(sy: f32, sx: f32, m: usize) -> [(usize, f32); 4] {
    let (y0, x0) = (sy.floor(), sx.floor());
    let (fy, fx) = (sy - y0, sx - x0);
    let mut out = [(0usize, 0f32); 4];
    for (t, (dy, dx, wt)) in [(0, 0, (1.0 - fy) * (1.0 - fx)), (0, 1, (1.0 - fy) * fx), (1, 0, fy * (1.0 - fx)), (1, 1, fy * fx)].into_iter().enumerate() {
        let (yy, xx) = (y0 as i64 + dy, x0 as i64 + dx);
        if wt <= 0.0 || yy < 0 || xx < 0 || yy >= m as i64 || xx >= m as i64 {
            continue;
        }
        out[t] = (yy as usize * m + xx as usize, wt);
    }
    out
}

/// Warps class weights bilinearly into a dense `[K + 2, c, c]` array (the dense form of
/// [`warp_sparse`]).
pub fn warp_inputs(s: &ClassWeights, w: &Warp) -> Vec<f32> {
    let plane = w.crop * w.crop;
    let (planes, entries) = warp_sparse(s, w);
    let mut out = vec![0f32; (s.classes + 2) * plane];
    out[..2 * plane].copy_from_slice(&planes);
    for (p, k, v) in entries {
        out[(2 + k as usize) * plane + p as usize] += v;
    }
    out
}

/// [`warp_inputs`] in sparse form: dense obstacle/explored planes `[2, c, c]` and the non-zero
/// class weights as `(pixel, class, weight)`.
pub fn warp_sparse(s: &ClassWeights, w: &Warp) -> (Vec<f32>, Vec<(u32, u16, f32)>) {
    let c = w.crop;
    let plane = c * c;
    let m = s.size;
    let off = offsets(&s.entries, m * m);
    let mut planes = vec![0f32; 2 * plane];
    let mut entries = Vec::with_capacity(plane);
    let mut acc: Vec<(u16, f32)> = Vec::with_capacity(8);
    let sources = w.sources();
    for r in 0..c {
        for col in 0..c {
            let (sy, sx) = sources.at(r, col);
            let p = r * c + col;
            acc.clear();
            for (i, wt) in bilinear_taps(sy, sx, m) {
                if wt <= 0.0 {
                    continue;
                }
                planes[p] += wt * s.obstacle[i];
                planes[plane + p] += wt * s.explored[i];
                for &(_, k, v) in &s.entries[off[i] as usize..off[i + 1] as usize] {
                    match acc.iter_mut().find(|a| a.0 == k) {
                        Some(a) => a.1 += wt * v,
                        None => acc.push((k, wt * v)),
                    }
                }
            }
            acc.sort_unstable_by_key(|a| a.0);
            entries.extend(acc.iter().filter(|a| a.1 != 0.0).map(|&(k, v)| (p as u32, k, v)));
        }
    }
    (planes, entries)
}

/// Warps a dense `[channels, M, M]` map (a language or vision map) bilinearly into
/// `[channels, c, c]`, with the arithmetic of [`warp_sparse`]; pixels off the map read 0. Both
/// are linear, so the warp of a language map is the language map of the warped class weights.
pub fn warp_dense(map: &[f32], channels: usize, m: usize, w: &Warp) -> Vec<f32> {
    let c = w.crop;
    let plane = c * c;
    // The bilinear taps of every output pixel once (source cell, weight; weight 0 = none),
    // then one pass per channel: each channel's plane is read in a small window, not strided
    // across all channels per pixel.
    let mut taps = vec![(0u32, 0f32); 4 * plane];
    let sources = w.sources();
    for r in 0..c {
        for col in 0..c {
            let (sy, sx) = sources.at(r, col);
            let p = r * c + col;
            for (t, (i, wt)) in bilinear_taps(sy, sx, m).into_iter().enumerate() {
                taps[4 * p + t] = (i as u32, wt);
            }
        }
    }
    let mut out = vec![0f32; channels * plane];
    for (src, dst) in map.chunks_exact(m * m).zip(out.chunks_exact_mut(plane)).take(channels) {
        for (o, t) in dst.iter_mut().zip(taps.chunks_exact(4)) {
            *o = t.iter().map(|&(i, wt)| wt * src[i as usize]).sum();
        }
    }
    out
}

/// Nearest-neighbour warp of a dense `M × M` plane.
pub fn warp_nearest(plane: &[f32], m: usize, w: &Warp) -> Vec<f32> {
    warp_nearest_by(m, w, |cell| plane[cell])
}

/// Nearest-neighbour warp of an `M × M` map given by `value(cell)` (read only at the cells the
/// crop lands on; pixels off the map get `T::default()`).
pub fn warp_nearest_by<T: Copy + Default>(m: usize, w: &Warp, value: impl Fn(usize) -> T) -> Vec<T> {
    let c = w.crop;
    let mut out = vec![T::default(); c * c];
    let sources = w.sources();
    for r in 0..c {
        for col in 0..c {
            let (sy, sx) = sources.at(r, col);
            let (yy, xx) = ((sy + 0.5).floor() as i64, (sx + 0.5).floor() as i64);
            if yy >= 0 && xx >= 0 && yy < m as i64 && xx < m as i64 {
                out[r * c + col] = value(yy as usize * m + xx as usize);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The per-pixel formula [`Sources`] hoists the trigonometry out of, as it was written.
    fn reference_source(w: &Warp, r: usize, c: usize) -> (f32, f32) {
        let h = w.crop as f32 / 2.0;
        let mut y = (r as f32 + 0.5 - h) * w.scale;
        let mut x = (c as f32 + 0.5 - h) * w.scale;
        if w.flip_h {
            x = -x;
        }
        if w.flip_v {
            y = -y;
        }
        let (s, co) = w.angle.sin_cos();
        let (xr, yr) = (co * x - s * y, s * x + co * y);
        (w.center.0 + yr - 0.5, w.center.1 + xr - 0.5)
    }

    /// The per-pixel inverse [`Sources::covers`] hoists the trigonometry out of, as it was written.
    fn reference_covers(w: &Warp, row: usize, col: usize) -> bool {
        let h = w.crop as f32 / 2.0;
        let (yr, xr) = ((row as f32 + 0.5 - w.center.0) / w.scale, (col as f32 + 0.5 - w.center.1) / w.scale);
        let (s, co) = w.angle.sin_cos();
        let (mut x, mut y) = (co * xr + s * yr, -s * xr + co * yr);
        if w.flip_h {
            x = -x;
        }
        if w.flip_v {
            y = -y;
        }
        let inside = |v: f32| (0.0..w.crop as f32).contains(&(v + h));
        inside(x) && inside(y)
    }

    #[test]
    fn sources_and_covers_equal_the_per_pixel_formulas_to_the_bit() {
        for (i, angle) in [0.0f32, 0.3, std::f32::consts::FRAC_PI_2, -2.7].into_iter().enumerate() {
            let w = Warp { crop: 33, center: (40.25, 17.5), angle, flip_h: i & 1 == 1, flip_v: i & 2 == 2, scale: [1.0, 2.0][i % 2] };
            let sources = w.sources();
            for r in 0..w.crop {
                for c in 0..w.crop {
                    let (a, b) = (sources.at(r, c), reference_source(&w, r, c));
                    assert_eq!((a.0.to_bits(), a.1.to_bits()), (b.0.to_bits(), b.1.to_bits()), "warp {w:?} pixel ({r}, {c})");
                    assert_eq!(w.source(r, c), a);
                }
            }
            // the inverse, over source pixels around and beyond the crop (it spans up to 66 pixels)
            for row in 0..90 {
                for col in 0..70 {
                    assert_eq!(sources.covers(row, col), reference_covers(&w, row, col), "warp {w:?} source pixel ({row}, {col})");
                    assert_eq!(w.covers(row, col), sources.covers(row, col));
                }
            }
        }
    }

    #[test]
    fn the_plain_crop_reads_the_pixels_around_its_centre_and_covers_them() {
        let w = Warp { crop: 8, center: (20.0, 30.0), angle: 0.0, flip_h: false, flip_v: false, scale: 1.0 };
        assert_eq!(w.source(0, 0), (16.0, 26.0));
        assert_eq!(w.source(7, 3), (23.0, 29.0));
        assert!(w.covers(16, 26) && w.covers(23, 33) && !w.covers(15, 26) && !w.covers(24, 30));
    }
}
