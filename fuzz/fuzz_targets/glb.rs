//! GLB / glTF reader (through a file, as users hand them over), with a one-instance table.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

static TABLE: OnceLock<ovexp::scene::semantic_txt::SemanticTable> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let table = TABLE.get_or_init(|| {
        ovexp::scene::semantic_txt::SemanticTable::parse("HM3D Semantic Annotations\n1,FF0000,\"chair\",0\n2,00FF00,\"wall\",0\n", std::path::Path::new("t")).unwrap()
    });
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f.semantic.glb");
    std::fs::write(&p, data).unwrap();
    let _ = ovexp::scene::glb::read_glb(&p, table);
});
