//! `ovexp-data merge` of one part folder whose `manifest.json` is the input (shard files that the
//! manifest names as plain file names exist, empty): an error or a merge, and nothing written
//! outside the output folder.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().unwrap();
    let part = dir.path().join("part");
    std::fs::create_dir_all(part.join("shards")).unwrap();
    std::fs::write(part.join("manifest.json"), data).unwrap();
    if let Ok(v) = serde_json::from_slice::<serde_json::Value>(data) {
        for s in v["scenes"].as_array().into_iter().flatten() {
            if let Some(name) = s["shard"].as_str().filter(|n| ovexp::store::dataset::is_plain_file_name(n)) {
                let _ = std::fs::write(part.join("shards").join(name), b"");
            }
        }
    }
    let out = dir.path().join("out/merged");
    let _ = ovexp::factory::merge(std::slice::from_ref(&part), &out);
    let mut names: Vec<String> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert!(names.iter().all(|n| n == "part" || n == "out"), "merge wrote outside its output: {names:?}");
});
