//! GLB / glTF reader (through a file, as users hand them over), with a one-instance table.
//!
//! gltf 1.4 panics on some malformed documents inside its own validation; `read_glb` catches
//! those panics and answers an error naming the file, so this target replaces libfuzzer's
//! abort-on-any-panic hook with a silent one: only a panic escaping `read_glb` (which
//! `fuzz_target!` still turns into an abort) is a crash.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::sync::{Once, OnceLock};

static TABLE: OnceLock<ovexp::scene::semantic_txt::SemanticTable> = OnceLock::new();
static QUIET: Once = Once::new();

fuzz_target!(|data: &[u8]| {
    QUIET.call_once(|| std::panic::set_hook(Box::new(|_| {})));
    let table = TABLE.get_or_init(|| {
        ovexp::scene::semantic_txt::SemanticTable::parse("HM3D Semantic Annotations\n1,FF0000,\"chair\",0\n2,00FF00,\"wall\",0\n", std::path::Path::new("t")).unwrap()
    });
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("f.semantic.glb");
    std::fs::write(&p, data).unwrap();
    let _ = ovexp::scene::glb::read_glb(&p, table);
});
