//! The depth camera: a level pinhole camera on the agent (0.88 m, HFOV 79°, 160×120 by default,
//! depth 0.5–5 m as in SemExp/PEANUT mapping), rendered by exact ray casting against the voxel
//! grid. Occlusion is exact: every pixel returns the first voxel its ray enters.
//!
//! Because the camera is level, all pixels of an image column share one vertical plane: each
//! column walks the floor-plan grid once (2D DDA) and, per cell, resolves the run-length spans of
//! the voxel column against the pixels' ray heights. This is the same result as a 3D DDA per
//! pixel at a fraction of the cost (tested against a per-pixel reference).

use crate::scene::{EMPTY, Scene, VoxelGrid};

use super::Pose;

/// Camera settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    pub width: usize,
    pub height: usize,
    /// Horizontal field of view (degrees).
    pub hfov_degrees: f32,
    /// Camera height above the floor (m).
    pub camera_height: f32,
    pub min_depth: f32,
    pub max_depth: f32,
}

impl Default for CameraConfig {
    /// SemExp/PEANUT mapping resolution 160×120, HFOV 79°, 0.88 m, depth 0.5–5 m.
    fn default() -> Self {
        CameraConfig { width: 160, height: 120, hfov_degrees: 79.0, camera_height: 0.88, min_depth: 0.5, max_depth: 5.0 }
    }
}

/// One valid depth pixel: world point and instance id.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub id: u16,
    /// z-depth along the optical axis (m).
    pub depth: f32,
    /// Pixel index `v * width + u`.
    pub pixel: u32,
}

/// A scene prepared for rendering: run-length spans `(y0, y1, id)` per voxel column.
#[derive(Debug, Clone)]
pub struct SpanScene {
    origin: [f32; 3],
    size: f32,
    dims: [usize; 3],
    offsets: Vec<u32>,
    spans: Vec<(u16, u16, u16)>,
}

impl SpanScene {
    /// Run-length encodes the grid's columns.
    pub fn new(grid: &VoxelGrid) -> Self {
        let (w, d) = (grid.dims[0], grid.dims[2]);
        let mut offsets = Vec::with_capacity(w * d + 1);
        let mut spans = Vec::new();
        offsets.push(0);
        for z in 0..d {
            for x in 0..w {
                let col = grid.column(x, z);
                let mut y = 0;
                while y < col.len() {
                    let id = col[y];
                    if id == EMPTY {
                        y += 1;
                        continue;
                    }
                    let start = y;
                    while y < col.len() && col[y] == id {
                        y += 1;
                    }
                    spans.push((start as u16, y as u16, id));
                }
                offsets.push(spans.len() as u32);
            }
        }
        SpanScene { origin: grid.origin, size: grid.size, dims: grid.dims, offsets, spans }
    }

    /// For a scene.
    pub fn from_scene(scene: &Scene) -> Self {
        Self::new(&scene.grid)
    }

    #[inline]
    fn column(&self, x: usize, z: usize) -> &[(u16, u16, u16)] {
        let c = z * self.dims[0] + x;
        &self.spans[self.offsets[c] as usize..self.offsets[c + 1] as usize]
    }
}

/// Camera intrinsics and pose in the floor plane: focal length `f` (pixels), centre
/// `(cx, cy) = ((W-1)/2, (H-1)/2)` (SemExp `depth_utils`), height `cam_y`, forward `(fx, fz)`
/// and right `(rx, rz)` unit vectors.
struct Pinhole {
    w: usize,
    h: usize,
    f: f32,
    cx: f32,
    cy: f32,
    cam_y: f32,
    fx: f32,
    fz: f32,
    rx: f32,
    rz: f32,
}

impl Pinhole {
    fn new(cam: &CameraConfig, pose: Pose, floor: f32) -> Self {
        let (w, h) = (cam.width, cam.height);
        let (fx, fz) = pose.forward();
        Pinhole {
            w,
            h,
            f: (w as f32 / 2.0) / (cam.hfov_degrees.to_radians() / 2.0).tan(),
            cx: (w as f32 - 1.0) / 2.0,
            cy: (h as f32 - 1.0) / 2.0,
            cam_y: floor + cam.camera_height,
            fx,
            fz,
            rx: pose.heading.cos(),
            rz: -pose.heading.sin(),
        }
    }
}

/// Renders the depth camera at `pose` on a floor at height `floor`; appends valid hits to `out`.
pub fn render(scene: &SpanScene, cam: &CameraConfig, pose: Pose, floor: f32, out: &mut Vec<Hit>) {
    let Pinhole { w, h, f, cx, cy, cam_y, fx, fz, rx, rz } = Pinhole::new(cam, pose, floor);
    let mut hit = vec![false; h];
    for u in 0..w {
        let xc = (u as f32 - cx) / f;
        let nu = (1.0 + xc * xc).sqrt();
        let (dx, dz) = ((fx + xc * rx) / nu, (fz + xc * rz) / nu);
        hit.iter_mut().for_each(|v| *v = false);
        let mut remaining = h;
        let t_max = cam.max_depth * nu;
        let t_min = cam.min_depth * nu;
        // 2D DDA over the x–z cells.
        let s = scene.size;
        let gx = (pose.x - scene.origin[0]) / s;
        let gz = (pose.z - scene.origin[2]) / s;
        if gx < 0.0 || gz < 0.0 {
            continue;
        }
        let (mut ix, mut iz) = (gx.floor() as isize, gz.floor() as isize);
        let (step_x, t_delta_x, mut t_next_x) = dda_axis(gx, dx, s);
        let (step_z, t_delta_z, mut t_next_z) = dda_axis(gz, dz, s);
        let mut t_in = 0.0f32;
        while remaining > 0 && t_in < t_max {
            if ix < 0 || iz < 0 || ix as usize >= scene.dims[0] || iz as usize >= scene.dims[2] {
                break;
            }
            let t_out = t_next_x.min(t_next_z).min(t_max);
            let ta = t_in.max(1e-4);
            for &(y0, y1, id) in scene.column(ix as usize, iz as usize) {
                let a = scene.origin[1] + y0 as f32 * s - cam_y;
                let b = scene.origin[1] + y1 as f32 * s - cam_y;
                // slopes k (height per horizontal metre) whose ray meets [a, b) within [ta, t_out]
                let k_lo = (a / ta).min(a / t_out);
                let k_hi = (b / ta).max(b / t_out);
                // k_v = (cy - v) / (f nu)  ⇒  v = cy - k f nu
                let v_lo = ((cy - k_hi * f * nu).ceil().max(0.0)) as usize;
                let v_hi_f = cy - k_lo * f * nu;
                if v_hi_f < 0.0 {
                    continue;
                }
                let v_hi = (v_hi_f.floor() as usize).min(h - 1);
                for v in v_lo..=v_hi {
                    if hit[v] {
                        continue;
                    }
                    let k = (cy - v as f32) / (f * nu);
                    // first t in [ta, t_out] where t k ∈ [a, b]
                    let t_hit = if k * ta >= a && k * ta <= b {
                        ta
                    } else if k > 0.0 {
                        a / k
                    } else if k < 0.0 {
                        b / k
                    } else {
                        continue;
                    };
                    if !(t_hit >= ta - 1e-5 && t_hit <= t_out + 1e-5) {
                        continue;
                    }
                    hit[v] = true;
                    remaining -= 1;
                    if t_hit >= t_min && t_hit <= t_max {
                        out.push(Hit { x: pose.x + dx * t_hit, y: cam_y + k * t_hit, z: pose.z + dz * t_hit, id, depth: t_hit / nu, pixel: (v * w + u) as u32 });
                    }
                }
            }
            t_in = t_out;
            if t_next_x < t_next_z {
                ix += step_x;
                t_next_x += t_delta_x;
            } else {
                iz += step_z;
                t_next_z += t_delta_z;
            }
        }
    }
}

/// One back-projected depth pixel: world point and pixel index `v * width + u`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub pixel: u32,
}

/// Back-projects a depth image — z-depth along the optical axis in metres, row-major
/// `height × width` as [`render`] sees it (Habitat's depth sensor with `normalize_depth: false`)
/// — through the same pinhole as [`render`] (focal length from the HFOV, centre
/// `((W-1)/2, (H-1)/2)`, camera `camera_height` above `floor`, level, facing `pose.heading`).
/// Pixels outside `[min_depth, max_depth]` (0, NaN, beyond range) give no point. The world
/// points of a rendered frame come back as its [`Hit`]s (tested).
///
/// # Panics
/// If `depth.len() != width * height` (callers check the shape first).
pub fn back_project(cam: &CameraConfig, pose: Pose, floor: f32, depth: &[f32]) -> Vec<Point> {
    assert_eq!(depth.len(), cam.width * cam.height, "depth image must be height × width");
    let Pinhole { w, h, f, cx, cy, cam_y, fx, fz, rx, rz } = Pinhole::new(cam, pose, floor);
    let mut out = Vec::with_capacity(w * h / 2);
    for v in 0..h {
        let yc = (cy - v as f32) / f;
        for u in 0..w {
            let d = depth[v * w + u];
            if !(d >= cam.min_depth && d <= cam.max_depth) {
                continue;
            }
            let xc = (u as f32 - cx) / f;
            out.push(Point { x: pose.x + (fx + xc * rx) * d, y: cam_y + yc * d, z: pose.z + (fz + xc * rz) * d, pixel: (v * w + u) as u32 });
        }
    }
    out
}

/// One axis of a 2D DDA from grid coordinate `g` (cells) along direction component `d` over
/// cells of `size` metres: the cell step, the ray length per cell crossed, and the ray length to
/// the first cell boundary (infinite along an axis the ray does not move on).
#[inline]
fn dda_axis(g: f32, d: f32, size: f32) -> (isize, f32, f32) {
    let i = g.floor();
    if d > 0.0 {
        (1, size / d, (i + 1.0 - g) * size / d)
    } else if d < 0.0 {
        (-1, size / -d, (g - i) * size / -d)
    } else {
        (-1, f32::INFINITY, f32::INFINITY)
    }
}

/// Reference renderer: one 3D ray march per pixel in steps of `size / 20` (slow; for tests).
pub fn render_reference(grid: &VoxelGrid, cam: &CameraConfig, pose: Pose, floor: f32) -> Vec<Option<(u16, f32)>> {
    let Pinhole { w, h, f, cx, cy, cam_y, fx, fz, rx, rz } = Pinhole::new(cam, pose, floor);
    let mut out = vec![None; w * h];
    for v in 0..h {
        for u in 0..w {
            let xc = (u as f32 - cx) / f;
            let yc = (cy - v as f32) / f;
            let dir = [fx + xc * rx, yc, fz + xc * rz];
            let step = grid.size / 20.0;
            let mut zdepth = 0.0f32;
            while zdepth <= cam.max_depth {
                let p = [pose.x + dir[0] * zdepth, cam_y + dir[1] * zdepth, pose.z + dir[2] * zdepth];
                match grid.voxel_of(p) {
                    Some(vx) => {
                        let id = grid.get(vx[0], vx[1], vx[2]);
                        if id != EMPTY {
                            if zdepth >= cam.min_depth {
                                out[v * w + u] = Some((id, zdepth));
                            }
                            break;
                        }
                    }
                    None => break,
                }
                zdepth += step;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 6 m × 6 m room floor at y ∈ [-0.05, 0) (id 1) with a wall at z = -2 (id 2) that has a
    /// 1 m door gap at x ∈ [-0.5, 0.5); behind it, at z = -3, a box in line with the door (id 3)
    /// and one behind solid wall (id 4).
    fn wall_with_door() -> VoxelGrid {
        let mut g = VoxelGrid::new([-3.0, -0.05, -4.0], 0.05, [120, 60, 120]);
        let vox = |p: f32, o: f32| ((p - o) / 0.05).floor() as usize;
        for z in 0..120 {
            for x in 0..120 {
                let i = g.index(x, 0, z);
                g.ids[i] = 1;
            }
        }
        for x in 0..120 {
            let wx = -3.0 + (x as f32 + 0.5) * 0.05;
            if (-0.5..0.5).contains(&wx) {
                continue;
            }
            for y in 1..50 {
                for z in vox(-2.05, -4.0)..vox(-1.95, -4.0) {
                    let i = g.index(x, y, z);
                    g.ids[i] = 2;
                }
            }
        }
        for (id, cx) in [(3u16, 0.0f32), (4, 2.0)] {
            for x in vox(cx - 0.2, -3.0)..vox(cx + 0.2, -3.0) {
                for y in 1..16 {
                    for z in vox(-3.2, -4.0)..vox(-2.8, -4.0) {
                        let i = g.index(x, y, z);
                        g.ids[i] = id;
                    }
                }
            }
        }
        g
    }

    #[test]
    fn sees_through_the_door_but_not_through_the_wall() {
        let g = wall_with_door();
        let spans = SpanScene::new(&g);
        let cam = CameraConfig::default();
        for heading in [0.0f32, -0.3] {
            // standing at z = 0 facing −z (heading 0), then turned right towards the second box
            let pose = Pose { x: 0.0, z: 0.0, heading };
            let mut hits = Vec::new();
            render(&spans, &cam, pose, 0.0, &mut hits);
            let seen = |id: u16| hits.iter().filter(|h| h.id == id).count();
            assert!(seen(3) > 50, "box behind the door must be visible ({} px)", seen(3));
            assert_eq!(seen(4), 0, "box behind the wall must be hidden");
            // every hit behind the wall was reached through the door gap
            for h in hits.iter().filter(|h| h.z < -2.05) {
                let x_at_wall = pose.x + (h.x - pose.x) * (-2.0 - pose.z) / (h.z - pose.z);
                assert!((-0.55..0.55).contains(&x_at_wall), "hit {h:?} crossed the wall at x = {x_at_wall}");
            }
        }
    }

    #[test]
    fn back_projecting_a_rendered_depth_image_gives_back_its_hits() {
        let g = wall_with_door();
        let spans = SpanScene::new(&g);
        let cam = CameraConfig::default();
        for (i, heading) in [0.0f32, 0.7, -2.0].into_iter().enumerate() {
            let pose = Pose { x: -0.5 + 0.5 * i as f32, z: 0.2, heading };
            let mut hits = Vec::new();
            render(&spans, &cam, pose, 0.0, &mut hits);
            let mut depth = vec![0f32; cam.width * cam.height];
            for h in &hits {
                depth[h.pixel as usize] = h.depth;
            }
            let points = back_project(&cam, pose, 0.0, &depth);
            assert_eq!(points.len(), hits.len());
            let mut hits = hits.clone();
            hits.sort_by_key(|h| h.pixel);
            for (p, h) in points.iter().zip(&hits) {
                assert_eq!(p.pixel, h.pixel);
                let err = (p.x - h.x).abs().max((p.y - h.y).abs()).max((p.z - h.z).abs());
                assert!(err < 1e-3, "pixel {}: {p:?} vs {h:?}", p.pixel);
            }
        }
    }

    #[test]
    fn column_renderer_matches_per_pixel_ray_marching() {
        let g = wall_with_door();
        let spans = SpanScene::new(&g);
        let cam = CameraConfig { width: 64, height: 48, ..Default::default() };
        let (mut same, mut total) = (0, 0);
        for (i, heading) in [0.0f32, 0.7, -0.4, 2.5, -2.0].into_iter().enumerate() {
            let pose = Pose { x: -1.0 + 0.4 * i as f32, z: 0.3 - 0.2 * i as f32, heading };
            let mut hits = Vec::new();
            render(&spans, &cam, pose, 0.0, &mut hits);
            let reference = render_reference(&g, &cam, pose, 0.0);
            let mut fast = vec![None; cam.width * cam.height];
            for h in &hits {
                fast[h.pixel as usize] = Some((h.id, h.depth));
            }
            for (a, b) in fast.iter().zip(&reference) {
                total += 1;
                match (a, b) {
                    (None, None) => same += 1,
                    (Some((ia, da)), Some((ib, db))) if ia == ib && (da - db).abs() < 0.06 => same += 1,
                    _ => {}
                }
            }
        }
        assert!(same as f32 >= 0.99 * total as f32, "{same}/{total} pixels agree");
    }
}
