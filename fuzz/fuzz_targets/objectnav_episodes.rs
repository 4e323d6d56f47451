//! Habitat ObjectNav episode files (gzip JSON or plain JSON).
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("val.json.gz");
    std::fs::write(&p, data).unwrap();
    let _ = ovexp::eval::episodes::EpisodeSet::load(&p);
});
