//! Procedural houses through the real HM3DSem reader: synth → GLB + txt → reader must recover
//! every object's category and bounding box within one voxel; same seed → identical files.

use ovexp::scene::{self, LoadOptions};
use ovexp::synth;
use ovexp::vocab::Vocabulary;

#[test]
fn reader_recovers_every_object_category_and_box_within_one_voxel() {
    let vocab = Vocabulary::embedded();
    let root = tempfile::tempdir().unwrap();
    for index in [0usize, 4] {
        let house = synth::generate(21, index, vocab);
        let dir = house.write(root.path()).unwrap();
        let src = scene::SceneSource::from_glb(&dir.join(format!("{}.semantic.glb", house.id))).unwrap();
        assert_eq!(src.split.as_deref(), Some(house.split.as_str()));
        let s = scene::load(&src, vocab, &LoadOptions::default()).unwrap();
        assert_eq!(s.report.voxelize.unknown_colors, 0);
        assert_eq!(s.floors.len(), 1, "single storey: {:?}", s.floors);
        assert!(s.floors[0].abs() <= 0.051, "floor at {:?}", s.floors);
        let tol = 0.05 + 1e-3;
        let mut bad = Vec::new();
        for inst in &house.instances {
            let o = s.object(inst.id).unwrap_or_else(|| panic!("instance {} missing", inst.id));
            assert_eq!(o.raw_name, inst.raw_name);
            let expect = match &inst.category {
                Some(c) => vocab.find(c).unwrap().0,
                None => ovexp::vocab::Label::Structural,
            };
            assert_eq!(o.label, expect, "{} ({})", inst.raw_name, inst.id);
            let Some(b) = o.bounds else {
                bad.push(format!("{} {}: no voxels", inst.id, inst.raw_name));
                continue;
            };
            for k in 0..3 {
                if (b.min[k] - inst.bounds.min[k]).abs() > tol || (b.max[k] - inst.bounds.max[k]).abs() > tol {
                    bad.push(format!("{} {}: axis {k} {:?} vs {:?}", inst.id, inst.raw_name, (b.min[k], b.max[k]), (inst.bounds.min[k], inst.bounds.max[k])));
                }
            }
        }
        assert!(bad.is_empty(), "house {index}: {} of {} instances off:\n{}", bad.len(), house.instances.len(), bad.join("\n"));
    }
}

#[test]
fn same_seed_writes_byte_identical_files() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let vocab = Vocabulary::embedded();
    for out in [a.path(), b.path()] {
        synth::run(&synth::SynthConfig { count: 3, seed: 9, out: out.to_path_buf() }, vocab).unwrap();
    }
    let list = |p: &std::path::Path| {
        let mut v: Vec<_> = walk(p).into_iter().map(|f| (f.strip_prefix(p).unwrap().to_path_buf(), std::fs::read(&f).unwrap())).collect();
        v.sort();
        v
    };
    let (la, lb) = (list(a.path()), list(b.path()));
    assert_eq!(la.len(), 9, "3 houses × (glb, txt, layout)");
    assert!(la == lb, "files differ between two runs with the same seed");
}

fn walk(p: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(p).unwrap() {
        let path = e.unwrap().path();
        if path.is_dir() { out.extend(walk(&path)) } else { out.push(path) }
    }
    out
}
