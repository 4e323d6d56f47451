//! `semantic.txt` (HM3DSem instance table) parser.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = ovexp::scene::semantic_txt::SemanticTable::parse(&String::from_utf8_lossy(data), std::path::Path::new("fuzz.semantic.txt"));
});
