//! One shard record: a zstd frame of delta-encoded sparse map snapshots. The first byte picks
//! whether the rest is the compressed frame itself or a payload compressed here (so the fuzzer
//! reaches the decoder past zstd's checksum).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Some((&mode, rest)) = data.split_first() {
        if mode & 1 == 0 {
            let _ = ovexp::store::decode_record(rest);
        } else if let Ok(frame) = zstd::encode_all(rest, 1) {
            let _ = ovexp::store::decode_record(&frame);
        }
    }
});
