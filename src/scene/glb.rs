//! Reads an HM3DSem `semantic.glb` (or any glTF 2.0 file) into a world-frame triangle soup that
//! knows, for every surface point, which colour — hence which instance — it carries.
//!
//! Labelling follows habitat-sim (`ResourceManager::loadTextures`): the instance at a surface
//! point is the base-colour texel at the barycentrically interpolated `TEXCOORD_n` (nearest
//! texel, clamp to edge, raw RGB bytes). A primitive without a texture falls back to `COLOR_0`,
//! taken as raw bytes, or sRGB-encoded when that matches the descriptor better
//! (`BaseMesh::convertMeshColors`).

use std::path::Path;

use gltf::mesh::Mode;

use super::mesh_to_world;
use super::semantic_txt::SemanticTable;
use crate::{Error, Result};

/// A decoded RGB8 texture.
#[derive(Debug, Clone)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    /// Row-major RGB bytes, row 0 = top of the image (glTF UV v = 0).
    pub rgb: Vec<u8>,
}

impl Texture {
    /// Packed colour of the texel nearest to `uv` (clamp to edge).
    #[inline]
    pub fn sample_nearest(&self, uv: [f32; 2]) -> u32 {
        let x = texel_index(uv[0], self.width);
        let y = texel_index(uv[1], self.height);
        let i = 3 * (y as usize * self.width as usize + x as usize);
        (self.rgb[i] as u32) << 16 | (self.rgb[i + 1] as u32) << 8 | self.rgb[i + 2] as u32
    }
}

#[inline]
fn texel_index(u: f32, n: u32) -> u32 {
    let t = (u * n as f32).floor();
    if t.is_nan() || t < 0.0 { 0 } else { (t as u32).min(n - 1) }
}

/// How a primitive's surface carries instance colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Surface {
    /// Base-colour texture `texture` sampled at the interpolated UV.
    Texture { texture: u32 },
    /// Per-vertex `COLOR_0` (already converted to the encoding that matches the descriptor).
    VertexColor { srgb_encoded: bool },
    /// Neither: every point is instance 0 (Unknown).
    Unlabeled,
}

/// Counts gathered while reading.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct MeshStats {
    pub nodes: usize,
    pub primitives: usize,
    /// Primitives skipped because they are points or lines.
    pub skipped_primitives: usize,
    pub textured_primitives: usize,
    pub vertex_color_primitives: usize,
}

/// A labelled triangle soup in the Habitat world frame (metres, +Y up).
#[derive(Debug, Clone, Default)]
pub struct LabeledMesh {
    pub positions: Vec<[f32; 3]>,
    /// Per-vertex UV (`[0, 0]` where the primitive has none).
    pub uvs: Vec<[f32; 2]>,
    /// Per-vertex packed colour (0 where the primitive has none).
    pub colors: Vec<u32>,
    pub triangles: Vec<[u32; 3]>,
    /// Per-triangle index into `surfaces`.
    pub triangle_surface: Vec<u32>,
    pub surfaces: Vec<Surface>,
    pub textures: Vec<Texture>,
    pub stats: MeshStats,
}

impl LabeledMesh {
    /// Packed colour at barycentric coordinates `bary` of triangle `tri`.
    #[inline]
    pub fn color_at(&self, tri: usize, bary: [f32; 3]) -> u32 {
        let [a, b, c] = self.triangles[tri].map(|i| i as usize);
        match self.surfaces[self.triangle_surface[tri] as usize] {
            Surface::Texture { texture } => {
                let (ua, ub, uc) = (self.uvs[a], self.uvs[b], self.uvs[c]);
                let uv = [bary[0] * ua[0] + bary[1] * ub[0] + bary[2] * uc[0], bary[0] * ua[1] + bary[1] * ub[1] + bary[2] * uc[1]];
                self.textures[texture as usize].sample_nearest(uv)
            }
            Surface::VertexColor { .. } => {
                let k = if bary[0] >= bary[1] && bary[0] >= bary[2] {
                    a
                } else if bary[1] >= bary[2] {
                    b
                } else {
                    c
                };
                self.colors[k]
            }
            Surface::Unlabeled => 0,
        }
    }

    /// Axis-aligned bounds of all vertices, or `None` for an empty mesh.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let mut it = self.positions.iter();
        let first = *it.next()?;
        Some(it.fold((first, first), |(mut lo, mut hi), p| {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
            (lo, hi)
        }))
    }
}

/// Reads a `.glb`/`.gltf` file. `table` decides the COLOR_0 encoding per primitive.
///
/// Errors name the file: unreadable, not glTF, truncated buffers, missing or undecodable
/// textures, indices out of range, non-finite positions.
pub fn read_glb(path: &Path, table: &SemanticTable) -> Result<LabeledMesh> {
    // gltf validates indices and buffer bounds; catch_unwind turns any remaining panic on
    // adversarial input into an error instead of aborting a long run.
    check_images(path)?;
    let p = path.to_path_buf();
    let imported = std::panic::catch_unwind(move || gltf::import(&p)).map_err(|_| Error::format(path, "the glTF reader crashed on this file; it is malformed"))?;
    let (doc, buffers, images) = imported.map_err(|e| Error::format(path, describe_gltf_error(e)))?;
    let built = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| build(path, &doc, &buffers, &images, table)))
        .map_err(|_| Error::format(path, "malformed mesh data (the reader crashed); the file is corrupt"))?;
    built
}

/// Image records `gltf::import` would panic on (found by fuzzing): an image needs a `uri` or a
/// `bufferView` inside the file's views, and a `bufferView` image needs a `mimeType`.
fn check_images(path: &Path) -> Result<()> {
    let bytes = crate::io::read(path)?;
    // gltf-json's validation itself can panic on malformed documents
    let parsed = std::panic::catch_unwind(|| gltf::Gltf::from_slice(&bytes).ok()).map_err(|_| Error::format(path, "the glTF reader crashed on this file; it is malformed"))?;
    let Some(g) = parsed else {
        return Ok(()); // not parseable: the import below says why
    };
    let root = g.document.as_json();
    for (i, img) in root.images.iter().enumerate() {
        match (&img.buffer_view, &img.uri) {
            (Some(v), _) if v.value() >= root.buffer_views.len() => {
                return Err(Error::format(path, format!("image {i} points at bufferView {} of {}; the file is corrupt", v.value(), root.buffer_views.len())));
            }
            (Some(_), _) if img.mime_type.is_none() => {
                return Err(Error::format(path, format!("image {i} is stored in a bufferView without a mimeType; the file is corrupt")));
            }
            (None, None) => return Err(Error::format(path, format!("image {i} has neither a uri nor a bufferView; the file is corrupt"))),
            _ => {}
        }
    }
    Ok(())
}

fn describe_gltf_error(e: gltf::Error) -> String {
    match e {
        gltf::Error::Io(io) => format!("cannot read the file or a file it references: {io}"),
        gltf::Error::BufferLength { buffer, expected, actual } => {
            format!("truncated: buffer {buffer} holds {actual} bytes, the document declares {expected}")
        }
        gltf::Error::Image(img) => format!("cannot decode a texture: {img}"),
        other => format!("not a valid glTF/GLB file: {other}"),
    }
}

fn build(path: &Path, doc: &gltf::Document, buffers: &[gltf::buffer::Data], images: &[gltf::image::Data], table: &SemanticTable) -> Result<LabeledMesh> {
    let mut out = LabeledMesh::default();
    out.textures = images.iter().map(to_rgb8).collect::<std::result::Result<_, _>>().map_err(|m| Error::format(path, m))?;
    let roots: Vec<gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().collect(),
        None => {
            // No scene: every node that is nobody's child is a root.
            let mut is_child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    is_child[c.index()] = true;
                }
            }
            doc.nodes().filter(|n| !is_child[n.index()]).collect()
        }
    };
    let mut stack: Vec<(gltf::Node, [[f32; 4]; 4], usize)> = roots.into_iter().rev().map(|n| (n, IDENTITY, 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > 256 {
            return Err(Error::format(path, "node hierarchy deeper than 256 levels (a cycle?)"));
        }
        out.stats.nodes += 1;
        let world = mat_mul(&parent, &node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                add_primitive(path, &mut out, &prim, &world, buffers, table)?;
            }
        }
        for child in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((child, world, depth + 1));
        }
    }
    Ok(out)
}

const IDENTITY: [[f32; 4]; 4] = [[1., 0., 0., 0.], [0., 1., 0., 0.], [0., 0., 1., 0.], [0., 0., 0., 1.]];

/// Column-major 4×4 product `a · b`.
fn mat_mul(a: &[[f32; 4]; 4], b: &[[f32; 4]; 4]) -> [[f32; 4]; 4] {
    let mut r = [[0f32; 4]; 4];
    for c in 0..4 {
        for row in 0..4 {
            r[c][row] = (0..4).map(|k| a[k][row] * b[c][k]).sum();
        }
    }
    r
}

fn transform_point(m: &[[f32; 4]; 4], p: [f32; 3]) -> [f32; 3] {
    let mut r = [0f32; 3];
    for row in 0..3 {
        r[row] = m[0][row] * p[0] + m[1][row] * p[1] + m[2][row] * p[2] + m[3][row];
    }
    r
}

fn to_rgb8(img: &gltf::image::Data) -> std::result::Result<Texture, String> {
    use gltf::image::Format;
    let (w, h) = (img.width, img.height);
    let n = w as usize * h as usize;
    let px = &img.pixels;
    let rgb = match img.format {
        Format::R8G8B8 => px.clone(),
        Format::R8G8B8A8 => px.chunks_exact(4).flat_map(|c| [c[0], c[1], c[2]]).collect(),
        Format::R8 => px.iter().flat_map(|&v| [v, v, v]).collect(),
        Format::R8G8 => px.chunks_exact(2).flat_map(|c| [c[0], c[0], c[0]]).collect(),
        Format::R16G16B16 => px.chunks_exact(6).flat_map(|c| [c[1], c[3], c[5]]).collect(),
        Format::R16G16B16A16 => px.chunks_exact(8).flat_map(|c| [c[1], c[3], c[5]]).collect(),
        other => return Err(format!("texture format {other:?} cannot hold instance colours (need 8-bit RGB)")),
    };
    if rgb.len() != 3 * n || n == 0 {
        return Err(format!("texture of {w}×{h} has {} bytes of pixel data", px.len()));
    }
    Ok(Texture { width: w, height: h, rgb })
}

fn add_primitive(path: &Path, out: &mut LabeledMesh, prim: &gltf::Primitive, world: &[[f32; 4]; 4], buffers: &[gltf::buffer::Data], table: &SemanticTable) -> Result<()> {
    out.stats.primitives += 1;
    let mode = prim.mode();
    if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
        out.stats.skipped_primitives += 1;
        return Ok(());
    }
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
    let Some(positions) = reader.read_positions() else {
        return Err(Error::format(path, format!("mesh primitive {} has no POSITION data", prim.index())));
    };
    let base = out.positions.len() as u32;
    let n_before = out.positions.len();
    for p in positions {
        if !p.iter().all(|v| v.is_finite()) {
            return Err(Error::format(path, "a vertex position is NaN or infinite"));
        }
        out.positions.push(mesh_to_world(transform_point(world, p)));
    }
    let nv = out.positions.len() - n_before;
    // Labelling source.
    let texture = prim.material().pbr_metallic_roughness().base_color_texture();
    let surface = if let Some(info) = texture {
        let tex_index = info.texture().source().index();
        if tex_index >= out.textures.len() {
            return Err(Error::format(path, format!("material references missing image {tex_index}")));
        }
        let Some(uvs) = reader.read_tex_coords(info.tex_coord()) else {
            return Err(Error::format(path, format!("primitive {} is textured but has no TEXCOORD_{}", prim.index(), info.tex_coord())));
        };
        out.uvs.extend(uvs.into_f32());
        out.stats.textured_primitives += 1;
        Surface::Texture { texture: tex_index as u32 }
    } else {
        out.uvs.resize(out.positions.len(), [0.0; 2]);
        Surface::Unlabeled
    };
    out.uvs.resize(out.positions.len(), [0.0; 2]);
    // … and on colours that are not (u8 | u16 | f32) × (vec3 | vec4)
    if let Some(acc) = prim.get(&gltf::Semantic::Colors(0)) {
        use gltf::accessor::{DataType as T, Dimensions as D};
        if !matches!((acc.data_type(), acc.dimensions()), (T::U8 | T::U16 | T::F32, D::Vec3 | D::Vec4)) {
            return Err(Error::format(
                path,
                format!("primitive {} has COLOR_0 of type {:?} {:?}; glTF colours are vec3/vec4 of unsigned byte, short or float", prim.index(), acc.data_type(), acc.dimensions()),
            ));
        }
    }
    let surface = match (surface, reader.read_colors(0)) {
        (Surface::Unlabeled, Some(colors)) => {
            let floats: Vec<[f32; 4]> = colors.into_rgba_f32().collect();
            let raw: Vec<u32> = floats.iter().map(|c| pack(c.map(|v| quantize(v)))).collect();
            let enc: Vec<u32> = floats.iter().map(|c| pack(c.map(|v| quantize(linear_to_srgb(v))))).collect();
            let hits = |v: &[u32]| v.iter().filter(|&&c| table.id_for_color(c).is_some()).count();
            let srgb = hits(&enc) > hits(&raw);
            out.colors.extend(if srgb { enc } else { raw });
            out.stats.vertex_color_primitives += 1;
            Surface::VertexColor { srgb_encoded: srgb }
        }
        (s, _) => s,
    };
    out.colors.resize(out.positions.len(), 0);
    let surface_index = out.surfaces.len() as u32;
    out.surfaces.push(surface);
    // gltf 1.4 hits `unreachable!` on indices that are not unsigned integers (found by fuzzing)
    if let Some(acc) = prim.indices() {
        use gltf::accessor::DataType;
        if !matches!(acc.data_type(), DataType::U8 | DataType::U16 | DataType::U32) {
            return Err(Error::format(path, format!("primitive {} has indices of type {:?}; glTF indices are unsigned byte, short or int", prim.index(), acc.data_type())));
        }
    }
    let indices: Vec<u32> = match reader.read_indices() {
        Some(ix) => ix.into_u32().collect(),
        None => (0..nv as u32).collect(),
    };
    if let Some(&bad) = indices.iter().find(|&&i| i as usize >= nv) {
        return Err(Error::format(path, format!("primitive {} has index {bad} but only {nv} vertices", prim.index())));
    }
    let mut push = |a: u32, b: u32, c: u32| {
        if a != b && b != c && a != c {
            out.triangles.push([base + a, base + b, base + c]);
            out.triangle_surface.push(surface_index);
        }
    };
    match mode {
        Mode::Triangles => indices.chunks_exact(3).for_each(|t| push(t[0], t[1], t[2])),
        Mode::TriangleStrip => {
            for i in 2..indices.len() {
                if i % 2 == 0 {
                    push(indices[i - 2], indices[i - 1], indices[i]);
                } else {
                    push(indices[i - 1], indices[i - 2], indices[i]);
                }
            }
        }
        _ => {
            for i in 2..indices.len() {
                push(indices[0], indices[i - 1], indices[i]);
            }
        }
    }
    Ok(())
}

#[inline]
fn quantize(v: f32) -> u8 {
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

fn pack(c: [u8; 4]) -> u32 {
    (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32
}

/// The sRGB transfer function (linear → encoded), as Magnum's `toSrgb`.
pub fn linear_to_srgb(v: f32) -> f32 {
    if v <= 0.0031308 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_texel_clamps_to_edge() {
        let t = Texture { width: 2, height: 1, rgb: vec![1, 2, 3, 4, 5, 6] };
        assert_eq!(t.sample_nearest([0.25, 0.5]), 0x010203);
        assert_eq!(t.sample_nearest([0.75, 0.5]), 0x040506);
        assert_eq!(t.sample_nearest([-3.0, 9.0]), 0x010203);
        assert_eq!(t.sample_nearest([7.0, -1.0]), 0x040506);
        assert_eq!(t.sample_nearest([f32::NAN, 0.0]), 0x010203);
    }

    #[test]
    fn nested_transforms_compose_parent_first() {
        let t = |x: f32| {
            let mut m = IDENTITY;
            m[3][0] = x;
            m
        };
        let mut s = IDENTITY;
        s[0][0] = 2.0;
        // parent translates by 1, child scales x by 2: p=1 → 2·1 + 1 = 3
        let m = mat_mul(&t(1.0), &s);
        assert_eq!(transform_point(&m, [1.0, 0.0, 0.0]), [3.0, 0.0, 0.0]);
    }
}
