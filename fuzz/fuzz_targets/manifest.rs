//! `manifest.json` of a dataset folder (with an empty shard), opened, verified and read.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("manifest.json"), data).unwrap();
    std::fs::create_dir_all(dir.path().join("shards")).unwrap();
    if let Ok(ds) = ovexp::store::Dataset::open(dir.path()) {
        let _ = ds.verify();
        for i in 0..ds.manifest.episodes.len().min(4) {
            let _ = ds.read_episode(i);
        }
    }
});
