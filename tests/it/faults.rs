//! Faults: a full or read-only output folder (a small tmpfs, mounted in a private user and mount
//! namespace with `unshare -rm`) and a loader thread that panics (injected with OVEXP_FAULT_LOADER_PANIC) give
//! a clear error naming the cause, exit code 1, and leave nothing recorded as complete that is not.

use std::path::Path;
use std::process::Command;

/// Runs `script` in a private mount namespace with `$1` = a fresh mount point, `$2` = a folder
/// outside it (to copy results out), then `args` as `$3…`. Returns (stdout, stderr).
fn in_namespace(script: &str, args: &[&str]) -> (String, String) {
    let mnt = tempfile::tempdir().unwrap();
    let keep = tempfile::tempdir().unwrap();
    let o = Command::new("unshare")
        .args(["-rm", "sh", "-c", script, "sh", mnt.path().to_str().unwrap(), keep.path().to_str().unwrap()])
        .args(args)
        .output()
        .expect("unshare (util-linux) runs the fault tests in a private tmpfs");
    let (out, err) = (String::from_utf8_lossy(&o.stdout).into_owned(), String::from_utf8_lossy(&o.stderr).into_owned());
    assert!(out.contains("mounted"), "could not mount a tmpfs in a user namespace: {err}");
    (out, err)
}

fn houses() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for i in 0..2 {
        ovexp::synth::generate(0, i, ovexp::vocab::Vocabulary::embedded()).write(dir.path()).unwrap();
    }
    dir
}

#[test]
fn generate_into_a_full_or_read_only_folder_fails_clearly_and_records_nothing_incomplete() {
    let scenes = houses();
    let bin = env!("CARGO_BIN_EXE_ovexp-data");
    let script = r#"
        mount -t tmpfs -o size=24k tmpfs "$1" && echo mounted
        "$3" generate --scenes "$4" --out "$1/ds" --episodes-per-scene 2 --steps 100 --map-size 240; echo "rc=$?"
        if [ -f "$1/ds/manifest.json" ]; then "$3" verify "$1/ds" > /dev/null; echo "verify=$?"; else echo "no-manifest"; fi
        umount "$1"
        mount -t tmpfs -o ro tmpfs "$1"
        "$3" generate --scenes "$4" --out "$1/ds" --steps 100 --map-size 240; echo "ro_rc=$?"
    "#;
    let (out, err) = in_namespace(script, &[bin, scenes.path().to_str().unwrap()]);
    assert!(out.contains("rc=1\n"), "a full folder must fail with exit 1:\n{out}\n{err}");
    assert!(out.contains("no-manifest") || out.contains("verify=0"), "a manifest that does not verify was left:\n{out}");
    assert!(err.contains("No space left") || err.contains("os error 28"), "{err}");
    assert!(err.contains("/ds"), "the error names the file: {err}");
    assert!(out.contains("ro_rc=1"), "{out}");
    assert!(err.contains("Read-only") || err.contains("os error 30"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn fit_into_a_full_folder_fails_clearly_and_leaves_no_corrupt_checkpoint() {
    let data = tempfile::tempdir().unwrap();
    crate::util::tiny_dataset(data.path(), 3);
    let mut cfg = ovexp::train::TrainConfig::default();
    cfg.data.dir = data.path().to_path_buf();
    cfg.data.table = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors");
    cfg.model = ovexp::model::ModelConfig { crop: 96, ..Default::default() };
    cfg.optim.batch_size = 4;
    cfg.optim.epochs = 2;
    let cfg_path = data.path().join("c.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let script = r#"
        mount -t tmpfs -o size=2m tmpfs "$1" && echo mounted
        "$3" fit "$4" --out "$1/run" --max-steps 6; echo "rc=$?"
        cp -r "$1/run" "$2/run" 2>/dev/null; ls "$2/run"
        echo "kept=$2"
    "#;
    let (out, err) = in_namespace(script, &[env!("CARGO_BIN_EXE_ovexp-train"), cfg_path.to_str().unwrap()]);
    assert!(out.contains("rc=1\n"), "a full folder must fail with exit 1:\n{out}\n{err}");
    assert!(err.contains("No space left") || err.contains("os error 28"), "{err}");
    assert!(err.contains(".safetensors") || err.contains("optimizer") || err.contains(".json"), "the error names the file: {err}");
    assert!(!err.contains("panicked"), "{err}");
    // whatever checkpoint made it to disk is complete
    let kept = out.lines().find_map(|l| l.strip_prefix("kept=")).unwrap();
    let run = Path::new(kept).join("run");
    for e in std::fs::read_dir(&run).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if name.ends_with(".safetensors") {
            ovexp::model::checkpoint::load(&e.path(), &cfg.model, &burn::tensor::Device::flex()).unwrap_or_else(|e| panic!("{name}: {e}"));
        }
    }
}

/// A loader thread that panics mid-epoch fails the run (exit 1, the cause named) instead of
/// ending the epoch early and writing it as finished: the epochs before it are kept, that epoch
/// leaves no checkpoint and no metrics line.
#[test]
fn a_loader_panic_fails_fit_and_writes_no_checkpoint_for_that_epoch() {
    let data = tempfile::tempdir().unwrap();
    crate::util::tiny_dataset(data.path(), 3);
    let mut cfg = ovexp::train::TrainConfig::default();
    cfg.data.dir = data.path().to_path_buf();
    cfg.data.table = Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/embeddings/minilm-hm3dsem-ovexp92.safetensors");
    cfg.model = ovexp::model::ModelConfig { patch_dim: 32, hidden: 16, heads: 2, feed_forward: 32, dropout: 0.0, crop: 96, decoder_channels: [16, 8], ..Default::default() };
    cfg.optim.batch_size = 4;
    cfg.optim.epochs = 3;
    let cfg_path = data.path().join("c.toml");
    std::fs::write(&cfg_path, toml::to_string(&cfg).unwrap()).unwrap();
    let run = data.path().join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_ovexp-train")).arg("fit").arg(&cfg_path).arg("--out").arg(&run).env("OVEXP_FAULT_LOADER_PANIC", "1:1").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("loader thread panicked in epoch 1") && err.contains("injected loader fault"), "{err}");
    assert!(run.join("epoch-000.safetensors").exists(), "the finished epoch is kept");
    assert!(!run.join("epoch-001.safetensors").exists(), "the broken epoch wrote a checkpoint");
    assert_eq!(std::fs::read(run.join("last.safetensors")).unwrap(), std::fs::read(run.join("epoch-000.safetensors")).unwrap());
    let metrics = std::fs::read_to_string(run.join("metrics.jsonl")).unwrap();
    assert!(metrics.lines().all(|l| l.contains("\"epoch\":0")), "{metrics}");
}
