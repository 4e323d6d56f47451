//! Habitat ObjectNav episode files: the real HM3D v2 val_mini files in `../shared/reference/`
//! parse with the right counts; bad files are clear errors.

use std::path::PathBuf;

use ovexp::eval::episodes::EpisodeSet;

fn val_mini() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/objectnav/hm3d-v2-val_mini/val_mini.json.gz")
}

#[test]
fn hm3d_v2_val_mini_parses_with_the_right_counts() {
    let path = val_mini();
    if !path.exists() {
        eprintln!("skipped: {} is not on this machine", path.display());
        return;
    }
    let set = EpisodeSet::load(&path).unwrap();
    assert_eq!(set.episodes.len(), 30);
    assert_eq!(set.files.len(), 3, "shell + 2 content files");
    let count = |scene: &str, cat: &str| set.episodes.iter().filter(|e| e.scene == scene && e.category == cat).count();
    assert_eq!(count("TEEsavR23oF", "tv_monitor"), 5);
    assert_eq!(count("wcojb4TFT35", "chair"), 4);
    assert_eq!(set.goals[&("TEEsavR23oF".to_string(), "chair".to_string())].len(), 12);
    assert_eq!(set.goals[&("wcojb4TFT35".to_string(), "tv_monitor".to_string())].len(), 1);
    assert_eq!(set.categories.len(), 6);
    let e = set.episodes.iter().find(|e| e.episode_id == "7" && e.scene == "TEEsavR23oF").unwrap();
    assert_eq!(e.category, "bed");
    assert!((e.start.x + 3.99935).abs() < 1e-4 && (e.start.z + 2.67815).abs() < 1e-4);
    // [0, 0.86832, 0, -0.49601]: yaw = 2·atan2(0.86832, −0.49601)
    let yaw = ovexp::sim::wrap_angle((2.0 * 0.86832f64.atan2(-0.49601)) as f32);
    assert!((e.start.heading - yaw).abs() < 1e-4);
    assert_eq!(e.closest_goal_object_id, Some(516));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-eval")).arg("episodes-info").arg(&path).output().unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("30 episodes in 2 scenes"));
}

#[test]
fn bad_episode_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.json.gz");
    std::fs::write(&p, b"\x1f\x8b garbage").unwrap();
    assert!(EpisodeSet::load(&p).unwrap_err().to_string().contains("x.json.gz"));
    std::fs::write(&p, br#"{"episodes": [{"episode_id": 1}]}"#).unwrap();
    let e = EpisodeSet::load(&p).unwrap_err().to_string();
    assert!(e.contains("x.json.gz") && e.contains("ObjectNav"), "{e}");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_ovexp-eval")).arg("episodes-info").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
}
