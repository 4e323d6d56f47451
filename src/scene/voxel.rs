//! Dense voxel grid of instance ids and the watertight mesh voxelizer.
//!
//! Every voxel that a triangle passes through is set (exact triangle/box overlap test,
//! Akenine-Möller's separating axes), so 1-voxel-thin walls and floors stay closed. The label of
//! a voxel is sampled *per voxel*: the surface point of the overlapping triangle closest to the
//! voxel centre, looked up in the texture; where several triangles overlap one voxel, the one
//! passing closest to its centre wins (ties: lower instance id), so the result does not depend on
//! triangle order.

use super::glb::LabeledMesh;
use super::semantic_txt::SemanticTable;

/// Voxel value meaning "empty".
pub const EMPTY: u16 = u16::MAX;

/// A dense grid of instance ids in the Habitat world frame. Voxel `(x, y, z)` covers
/// `origin + [x, y, z] * size .. + size`; `y` is up. Storage is column-major (`y` fastest) so a
/// vertical column is contiguous.
#[derive(Debug, Clone, PartialEq)]
pub struct VoxelGrid {
    pub origin: [f32; 3],
    /// Edge length in metres (0.05 by default).
    pub size: f32,
    /// Number of voxels along x, y, z.
    pub dims: [usize; 3],
    /// Instance id per voxel, [`EMPTY`] where free.
    pub ids: Vec<u16>,
}

impl VoxelGrid {
    /// An empty grid.
    pub fn new(origin: [f32; 3], size: f32, dims: [usize; 3]) -> Self {
        VoxelGrid { origin, size, dims, ids: vec![EMPTY; dims[0] * dims[1] * dims[2]] }
    }

    /// Linear index of voxel `(x, y, z)`.
    #[inline]
    pub fn index(&self, x: usize, y: usize, z: usize) -> usize {
        (z * self.dims[0] + x) * self.dims[1] + y
    }

    /// Instance id at `(x, y, z)` ([`EMPTY`] if free).
    #[inline]
    pub fn get(&self, x: usize, y: usize, z: usize) -> u16 {
        self.ids[self.index(x, y, z)]
    }

    /// The vertical column at `(x, z)`, bottom first.
    #[inline]
    pub fn column(&self, x: usize, z: usize) -> &[u16] {
        let s = self.index(x, 0, z);
        &self.ids[s..s + self.dims[1]]
    }

    /// Voxel containing world point `p`, if inside the grid.
    pub fn voxel_of(&self, p: [f32; 3]) -> Option<[usize; 3]> {
        let mut v = [0usize; 3];
        for k in 0..3 {
            let t = ((p[k] - self.origin[k]) / self.size).floor();
            if !(t >= 0.0 && (t as usize) < self.dims[k]) {
                return None;
            }
            v[k] = t as usize;
        }
        Some(v)
    }

    /// World coordinates of the centre of voxel `v`.
    pub fn center(&self, v: [usize; 3]) -> [f32; 3] {
        [0, 1, 2].map(|k| self.origin[k] + (v[k] as f32 + 0.5) * self.size)
    }

    /// Number of occupied voxels.
    pub fn occupied(&self) -> usize {
        self.ids.iter().filter(|&&v| v != EMPTY).count()
    }
}

/// What the voxelizer saw.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct VoxelizeReport {
    /// Distinct surface colours that are not in the descriptor (labelled Unknown, id 0).
    pub unknown_colors: usize,
    /// Voxels labelled Unknown because of such colours.
    pub unknown_color_voxels: usize,
    pub triangles: usize,
}

/// Fraction of a voxel by which test boxes are shifted along +x, +y, +z (see [`voxelize`]).
pub const BOUNDARY_SHIFT: f32 = 1e-3;

/// Largest grid the voxelizer will allocate (about 1.2 GB of u16).
pub const MAX_VOXELS: usize = 600_000_000;

/// Voxelizes `mesh` at `size` metres per voxel, labelling voxels through `table`.
/// Returns `Err` with a message if the mesh is empty or its bounds are too large.
pub fn voxelize(mesh: &LabeledMesh, table: &SemanticTable, size: f32) -> Result<(VoxelGrid, VoxelizeReport), String> {
    let (lo, hi) = mesh.bounds().ok_or("the mesh has no vertices")?;
    if mesh.triangles.is_empty() {
        return Err("the mesh has no triangles".into());
    }
    // Grid aligned to multiples of `size`, padded by one voxel.
    let origin = lo.map(|v| ((v / size).floor() - 1.0) * size);
    let mut dims = [0usize; 3];
    for k in 0..3 {
        let n = ((hi[k] - origin[k]) / size).floor() + 2.0;
        if !(n.is_finite() && n > 0.0 && n < 1e6) {
            return Err(format!("scene bounds {lo:?}..{hi:?} are not plausible for metres"));
        }
        dims[k] = n as usize;
    }
    let total = dims[0].saturating_mul(dims[1]).saturating_mul(dims[2]);
    if total > MAX_VOXELS {
        return Err(format!("scene bounds {lo:?}..{hi:?} need {total} voxels at {size} m (limit {MAX_VOXELS}); use a coarser voxel size"));
    }
    let mut grid = VoxelGrid::new(origin, size, dims);
    let mut best = vec![u8::MAX; total];
    let mut unknown = std::collections::HashSet::new();
    let mut report = VoxelizeReport { triangles: mesh.triangles.len(), ..Default::default() };
    let inv = 1.0 / size;
    let half = 0.5 * size;
    // Boxes are shifted up by a hair so that a face lying exactly on a voxel boundary marks one
    // voxel (the one below it), not both: the shifted boxes still tile space, so nothing leaks.
    let shift = BOUNDARY_SHIFT * size;
    // Distances are quantised over [0, voxel diagonal/2].
    let dscale = 254.0 / (0.8661 * size);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let p = tri.map(|i| mesh.positions[i as usize]);
        let mut vlo = [0usize; 3];
        let mut vhi = [0usize; 3];
        for k in 0..3 {
            let mn = p[0][k].min(p[1][k]).min(p[2][k]);
            let mx = p[0][k].max(p[1][k]).max(p[2][k]);
            // one lower: the shifted box of the voxel below owns points just above a boundary
            vlo[k] = (((mn - origin[k]) * inv).floor().max(0.0) as usize).min(dims[k] - 1).saturating_sub(1);
            vhi[k] = (((mx - origin[k]) * inv).floor().max(0.0) as usize).min(dims[k] - 1);
        }
        let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
        if dot(n, n) == 0.0 {
            continue; // degenerate triangle: covers no area
        }
        // Walk the two axes across the dominant normal axis; along it, only voxels between the
        // plane heights at the cell's corners can overlap.
        let k = if n[0].abs() >= n[1].abs() && n[0].abs() >= n[2].abs() {
            0
        } else if n[1].abs() >= n[2].abs() {
            1
        } else {
            2
        };
        let (i_ax, j_ax) = ((k + 1) % 3, (k + 2) % 3);
        let d = dot(n, p[0]);
        for a in vlo[i_ax]..=vhi[i_ax] {
            for b in vlo[j_ax]..=vhi[j_ax] {
                let ca = origin[i_ax] + a as f32 * size;
                let cb = origin[j_ax] + b as f32 * size;
                let mut kmin = f32::INFINITY;
                let mut kmax = f32::NEG_INFINITY;
                for (u, v) in [(ca, cb), (ca + size, cb), (ca, cb + size), (ca + size, cb + size)] {
                    let h = (d - n[i_ax] * u - n[j_ax] * v) / n[k];
                    kmin = kmin.min(h);
                    kmax = kmax.max(h);
                }
                let k0 = (((kmin - origin[k]) * inv).floor().max(0.0) as usize).saturating_sub(1).max(vlo[k]);
                let k1 = (((kmax - origin[k]) * inv).floor().max(0.0) as usize).min(vhi[k]);
                for c in k0..=k1 {
                    let mut v = [0usize; 3];
                    v[i_ax] = a;
                    v[j_ax] = b;
                    v[k] = c;
                    let center = grid.center(v).map(|c| c + shift);
                    if !triangle_box_overlap(center, half, &p) {
                        continue;
                    }
                    let (q, bary) = closest_point_on_triangle(center, &p);
                    let dist = dot(sub(q, center), sub(q, center)).sqrt();
                    let dq = (dist * dscale).min(254.0) as u8;
                    let idx = grid.index(v[0], v[1], v[2]);
                    let color = mesh.color_at(t, bary);
                    let id = match table.id_for_color(color) {
                        Some(id) => id,
                        None => {
                            if color != 0 {
                                unknown.insert(color);
                            }
                            0
                        }
                    };
                    if dq < best[idx] || (dq == best[idx] && id < grid.ids[idx]) {
                        best[idx] = dq;
                        grid.ids[idx] = id;
                    }
                }
            }
        }
    }
    report.unknown_colors = unknown.len();
    if !unknown.is_empty() {
        report.unknown_color_voxels = grid.ids.iter().filter(|&&v| v == 0).count();
    }
    Ok((grid, report))
}

#[inline]
fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// Triangle / axis-aligned box overlap (Akenine-Möller 2001): 13 separating axes.
pub fn triangle_box_overlap(center: [f32; 3], half: f32, tri: &[[f32; 3]; 3]) -> bool {
    let v = [sub(tri[0], center), sub(tri[1], center), sub(tri[2], center)];
    // 1. box face normals
    for k in 0..3 {
        let mn = v[0][k].min(v[1][k]).min(v[2][k]);
        let mx = v[0][k].max(v[1][k]).max(v[2][k]);
        if mn > half || mx < -half {
            return false;
        }
    }
    let e = [sub(v[1], v[0]), sub(v[2], v[1]), sub(v[0], v[2])];
    // 2. triangle normal
    let n = cross(e[0], e[1]);
    let r = half * (n[0].abs() + n[1].abs() + n[2].abs());
    if dot(n, v[0]).abs() > r {
        return false;
    }
    // 3. the nine edge × axis cross products
    for edge in &e {
        for k in 0..3 {
            let mut axis = [0f32; 3];
            axis[k] = 1.0;
            let a = cross(*edge, axis);
            let p = [dot(a, v[0]), dot(a, v[1]), dot(a, v[2])];
            let mn = p[0].min(p[1]).min(p[2]);
            let mx = p[0].max(p[1]).max(p[2]);
            let r = half * (a[0].abs() + a[1].abs() + a[2].abs());
            if mn > r || mx < -r {
                return false;
            }
        }
    }
    true
}

/// Closest point of triangle `tri` to `p` and its barycentric coordinates (Ericson, RTCD 5.1.5).
pub fn closest_point_on_triangle(p: [f32; 3], tri: &[[f32; 3]; 3]) -> ([f32; 3], [f32; 3]) {
    let [a, b, c] = *tri;
    let ab = sub(b, a);
    let ac = sub(c, a);
    let ap = sub(p, a);
    let d1 = dot(ab, ap);
    let d2 = dot(ac, ap);
    if d1 <= 0.0 && d2 <= 0.0 {
        return (a, [1.0, 0.0, 0.0]);
    }
    let bp = sub(p, b);
    let d3 = dot(ab, bp);
    let d4 = dot(ac, bp);
    if d3 >= 0.0 && d4 <= d3 {
        return (b, [0.0, 1.0, 0.0]);
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (add_scaled(a, ab, v), [1.0 - v, v, 0.0]);
    }
    let cp = sub(p, c);
    let d5 = dot(ab, cp);
    let d6 = dot(ac, cp);
    if d6 >= 0.0 && d5 <= d6 {
        return (c, [0.0, 0.0, 1.0]);
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (add_scaled(a, ac, w), [1.0 - w, 0.0, w]);
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        let q = add_scaled(b, sub(c, b), w);
        return (q, [0.0, 1.0 - w, w]);
    }
    let denom = 1.0 / (va + vb + vc);
    let v = vb * denom;
    let w = vc * denom;
    (add_scaled(add_scaled(a, ab, v), ac, w), [1.0 - v - w, v, w])
}

#[inline]
fn add_scaled(a: [f32; 3], d: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] + d[0] * s, a[1] + d[1] * s, a[2] + d[2] * s]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::glb::Surface;
    use rand::{RngExt, SeedableRng};

    fn single_color_mesh(tris: &[[[f32; 3]; 3]]) -> LabeledMesh {
        let mut m = LabeledMesh::default();
        for t in tris {
            let b = m.positions.len() as u32;
            m.positions.extend_from_slice(t);
            m.triangles.push([b, b + 1, b + 2]);
            m.triangle_surface.push(0);
        }
        m.uvs = vec![[0.0; 2]; m.positions.len()];
        m.colors = vec![0x112233; m.positions.len()];
        m.surfaces.push(Surface::VertexColor { srgb_encoded: false });
        m
    }

    fn table() -> SemanticTable {
        SemanticTable::from_entries([crate::scene::semantic_txt::SemanticEntry { id: 7, color: 0x112233, raw_name: "wall".into(), region: 0 }])
    }

    #[test]
    fn thin_diagonal_wall_is_watertight() {
        // A 4 m × 2.5 m wall at 37° to the axes, zero thickness: seen from above, its voxels
        // must form an 8-connected chain with no gaps (rays must not pass between them).
        let (a, b) = ([0.0f32, 0.0, 0.0], [3.2f32, 0.0, 2.4]);
        let h = 2.5;
        let mesh = single_color_mesh(&[[a, b, [b[0], h, b[2]]], [a, [b[0], h, b[2]], [a[0], h, a[2]]]]);
        let (g, _) = voxelize(&mesh, &table(), 0.05).unwrap();
        let y = g.voxel_of([1.0, 1.2, 1.0]).unwrap()[1];
        // Walk along the wall: every sample point on it lies in an occupied voxel.
        for i in 0..400 {
            let t = (i as f32 + 0.37) / 400.0; // off voxel boundaries (they belong to the voxel below)
            let p = [a[0] + t * (b[0] - a[0]), 1.2, a[2] + t * (b[2] - a[2])];
            let v = g.voxel_of(p).unwrap();
            assert_eq!(g.get(v[0], y, v[2]), 7, "gap at {p:?}");
        }
        // Crossing the wall along x at any z must hit it (4-connected barrier check).
        for zi in 5..45 {
            let z = zi as f32 * 0.05 + 0.01;
            let hit = (0..g.dims[0]).any(|x| g.get(x, y, g.voxel_of([0.0, 1.2, z]).unwrap()[2]) == 7);
            assert!(hit, "no wall voxel at z={z}");
        }
    }

    #[test]
    fn voxelizer_sets_every_voxel_a_random_triangle_touches() {
        // Reference: dense per-voxel overlap test over the whole grid.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
        for _ in 0..30 {
            let tri: [[f32; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(0.0..0.6f32)));
            let mesh = single_color_mesh(&[tri]);
            let (g, _) = voxelize(&mesh, &table(), 0.05).unwrap();
            for z in 0..g.dims[2] {
                for y in 0..g.dims[1] {
                    for x in 0..g.dims[0] {
                        let c = g.center([x, y, z]).map(|c| c + BOUNDARY_SHIFT * 0.05);
                        let expect = triangle_box_overlap(c, 0.025, &tri);
                        assert_eq!(g.get(x, y, z) != EMPTY, expect, "{tri:?} voxel {x},{y},{z}");
                    }
                }
            }
        }
    }

    #[test]
    fn closest_point_matches_brute_force() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for _ in 0..200 {
            let tri: [[f32; 3]; 3] = std::array::from_fn(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0f32)));
            let p: [f32; 3] = std::array::from_fn(|_| rng.random_range(-2.0..2.0f32));
            let (q, bary) = closest_point_on_triangle(p, &tri);
            let d = dot(sub(q, p), sub(q, p));
            let mut best = f32::INFINITY;
            for i in 0..=100 {
                for j in 0..=(100 - i) {
                    let (u, v) = (i as f32 / 100.0, j as f32 / 100.0);
                    let s = [0, 1, 2].map(|k| tri[0][k] * (1.0 - u - v) + tri[1][k] * u + tri[2][k] * v);
                    best = best.min(dot(sub(s, p), sub(s, p)));
                }
            }
            assert!(d <= best + 1e-4, "{d} > {best}");
            let r = [0, 1, 2].map(|k| tri[0][k] * bary[0] + tri[1][k] * bary[1] + tri[2][k] * bary[2]);
            assert!(dot(sub(r, q), sub(r, q)) < 1e-8);
        }
    }
}
