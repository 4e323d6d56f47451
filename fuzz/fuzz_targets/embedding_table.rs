//! Embedding tables (safetensors with a name list in the metadata).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = ovexp::embed::EmbeddingTable::from_bytes(data);
});
