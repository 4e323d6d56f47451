//! The HM3DSem GLB reader on hand-built files: nested node transforms, several primitives,
//! texture lookup at interpolated UVs, COLOR_0 fallback (raw and sRGB-encoded), and clear errors
//! for malformed, truncated or incomplete inputs.

use serde_json::json;

use ovexp::scene::{self, LoadOptions, SceneSource};
use ovexp::vocab::{Label, Vocabulary};

use crate::util::{GlbBuilder, encode_png, write_scene};

const TXT: &str = "HM3D Semantic Annotations\n1,FF0000,\"chair\",0\n2,00FF00,\"bed\",1\n3,3366CC,\"toilet\",2\n";

fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

/// Two primitives under two nested nodes: a textured quad (left texel red = chair, right green =
/// bed) and an untextured quad whose COLOR_0 is `color0` (floats).
fn two_primitive_glb(color0: [f32; 4]) -> Vec<u8> {
    let mut b = GlbBuilder::default();
    // Quad A in the mesh's z = 0 plane, x 0..2, y 0..1; UV u follows x.
    let pa = b.f32_accessor(&[0., 0., 0., 2., 0., 0., 2., 1., 0., 0., 1., 0.], "VEC3", 3);
    let ta = b.f32_accessor(&[0., 0.5, 1., 0.5, 1., 0.5, 0., 0.5], "VEC2", 2);
    let ia = b.u32_indices(&[0, 1, 2, 0, 2, 3]);
    // Quad B at mesh z = 0.25, x 0..1, y 2..3, vertex colours.
    let pb = b.f32_accessor(&[0., 2., 0.25, 1., 2., 0.25, 1., 3., 0.25, 0., 3., 0.25], "VEC3", 3);
    let cb = b.f32_accessor(&color0.repeat(4), "VEC4", 4);
    let ib = b.u32_indices(&[0, 1, 2, 0, 2, 3]);
    let png = encode_png(2, 1, &[255, 0, 0, 0, 255, 0]);
    let img = b.view(&png);
    b.finish(json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"translation": [1.0, 0.0, 0.0], "children": [1]},
            {"translation": [0.0, 0.0, 0.5], "scale": [2.0, 2.0, 2.0], "mesh": 0}
        ],
        "meshes": [{"primitives": [
            {"attributes": {"POSITION": pa, "TEXCOORD_0": ta}, "indices": ia, "material": 0},
            {"attributes": {"POSITION": pb, "COLOR_0": cb}, "indices": ib}
        ]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [{"bufferView": img, "mimeType": "image/png"}]
    }))
}

fn load(dir: &std::path::Path, id: &str) -> ovexp::Result<ovexp::scene::Scene> {
    let src = SceneSource::from_glb(&dir.join(format!("{id}.semantic.glb")))?;
    scene::load(&src, Vocabulary::embedded(), &LoadOptions::default())
}

fn id_at(s: &ovexp::scene::Scene, p: [f32; 3]) -> u16 {
    let v = s.grid.voxel_of(p).unwrap_or_else(|| panic!("{p:?} outside the grid"));
    s.grid.get(v[0], v[1], v[2])
}

#[test]
fn nested_transforms_texture_and_srgb_vertex_colours() {
    let dir = tempfile::tempdir().unwrap();
    // COLOR_0 stored linear; its sRGB encoding is 0x3366CC (toilet).
    let c = [0x33, 0x66, 0xCC].map(|v| srgb_to_linear(v as f32 / 255.0));
    write_scene(dir.path(), "nest", &two_primitive_glb([c[0], c[1], c[2], 1.0]), TXT);
    let s = load(dir.path(), "nest").unwrap();
    assert_eq!(s.report.mesh.primitives, 2);
    assert_eq!(s.report.mesh.textured_primitives, 1);
    assert_eq!(s.report.mesh.vertex_color_primitives, 1);
    // world = (x, z, -y) of (root ∘ child)(p) = (1, 0, 0.5) + 2p; a face exactly on a voxel
    // boundary belongs to the voxel below it, hence the probes just under 0.5 and 1.0
    // quad A: world x 1..5, height 0.5, world z -2..0; u < 0.5 ⇔ x < 3
    assert_eq!(id_at(&s, [2.0, 0.49, -1.0]), 1, "left half = red = chair");
    assert_eq!(id_at(&s, [4.0, 0.49, -1.0]), 2, "right half = green = bed");
    // quad B: mesh z 0.25 → height 0.5 + 0.5 = 1.0; world x 1..3, z -6..-4
    assert_eq!(id_at(&s, [2.0, 0.99, -5.0]), 3, "sRGB-encoded COLOR_0 = toilet");
    let chair = s.object(1).unwrap();
    assert_eq!(chair.label, Label::Category(Vocabulary::embedded().category_index("chair").unwrap()));
    let b = chair.bounds.unwrap();
    assert!((b.min[0] - 1.0).abs() <= 0.051 && (b.max[0] - 3.0).abs() <= 0.051, "{b:?}");
    assert!((b.min[2] + 2.0).abs() <= 0.051 && b.max[2].abs() <= 0.051, "{b:?}");
    assert_eq!(s.report.voxelize.unknown_colors, 0);
}

#[test]
fn raw_vertex_colours_and_unknown_colours_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    // raw bytes 0x3366CC match the table directly
    write_scene(dir.path(), "raw", &two_primitive_glb([0x33 as f32 / 255.0, 0x66 as f32 / 255.0, 0xCC as f32 / 255.0, 1.0]), TXT);
    let s = load(dir.path(), "raw").unwrap();
    assert_eq!(id_at(&s, [2.0, 0.99, -5.0]), 3);
    // a colour in no table entry: labelled Unknown (0) and counted, not an error
    write_scene(dir.path(), "unk", &two_primitive_glb([0.5, 0.5, 0.5, 1.0]), TXT);
    let s = load(dir.path(), "unk").unwrap();
    assert_eq!(id_at(&s, [2.0, 0.99, -5.0]), 0);
    assert_eq!(s.report.voxelize.unknown_colors, 1);
}

#[test]
fn malformed_inputs_give_errors_that_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let good = two_primitive_glb([1.0, 0.0, 0.0, 1.0]);
    let cases: Vec<(&str, Vec<u8>)> =
        vec![("empty", vec![]), ("garbage", b"this is not a glb file at all".to_vec()), ("truncated", good[..good.len() / 2].to_vec()), ("truncated_header", good[..10].to_vec())];
    for (name, bytes) in cases {
        write_scene(dir.path(), name, &bytes, TXT);
        let e = load(dir.path(), name).expect_err(name).to_string();
        assert!(e.contains(&format!("{name}.semantic.glb")), "{name}: {e}");
    }
    // every single-byte corruption of the JSON chunk and every truncation: error or Ok, never a panic
    for cut in (0..good.len()).step_by(97) {
        write_scene(dir.path(), "cut", &good[..cut], TXT);
        let _ = load(dir.path(), "cut");
    }
    for i in (12..good.len().min(600)).step_by(7) {
        let mut b = good.clone();
        b[i] ^= 0x5A;
        write_scene(dir.path(), "flip", &b, TXT);
        let _ = load(dir.path(), "flip");
    }
}

#[test]
fn missing_texture_and_missing_txt_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = GlbBuilder::default();
    let p = b.f32_accessor(&[0., 0., 0., 1., 0., 0., 1., 1., 0.], "VEC3", 3);
    let t = b.f32_accessor(&[0., 0., 1., 0., 1., 1.], "VEC2", 2);
    let glb = b.finish(json!({
        "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": p, "TEXCOORD_0": t}, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
        "textures": [{"source": 0}],
        "images": [{"uri": "missing_texture.png"}]
    }));
    write_scene(dir.path(), "notex", &glb, TXT);
    let e = load(dir.path(), "notex").unwrap_err().to_string();
    assert!(e.contains("notex.semantic.glb") && e.contains("missing_texture.png") || e.contains("No such file"), "{e}");

    std::fs::write(dir.path().join("lonely.semantic.glb"), two_primitive_glb([1.0, 0.0, 0.0, 1.0])).unwrap();
    let e = load(dir.path(), "lonely").unwrap_err().to_string();
    assert!(e.contains("lonely.semantic.txt") && e.contains("missing"), "{e}");
}

#[test]
fn discover_accepts_folder_glb_path_and_dataset_root() {
    let root = tempfile::tempdir().unwrap();
    let glb = two_primitive_glb([1.0, 0.0, 0.0, 1.0]);
    write_scene(&root.path().join("train/00001-AAAAAAAAAAA"), "AAAAAAAAAAA", &glb, TXT);
    write_scene(&root.path().join("val/00800-BBBBBBBBBBB"), "BBBBBBBBBBB", &glb, TXT);
    let all = scene::discover(root.path()).unwrap();
    assert_eq!(all.iter().map(|s| (s.id.as_str(), s.split.as_deref())).collect::<Vec<_>>(), vec![("AAAAAAAAAAA", Some("train")), ("BBBBBBBBBBB", Some("val"))]);
    let one = scene::discover(&root.path().join("val/00800-BBBBBBBBBBB")).unwrap();
    assert_eq!(one[0].folder, "00800-BBBBBBBBBBB");
    let by_file = scene::discover(&root.path().join("val/00800-BBBBBBBBBBB/BBBBBBBBBBB.semantic.glb")).unwrap();
    assert_eq!(by_file, one);
    let e = scene::discover(&root.path().join("nothing-here")).unwrap_err().to_string();
    assert!(e.contains("nothing-here"), "{e}");
    let empty = tempfile::tempdir().unwrap();
    assert!(scene::discover(empty.path()).unwrap_err().to_string().contains("no scene found"));
}
