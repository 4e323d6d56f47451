//! Crash-safe file output: everything the toolkit writes goes to a temporary file beside the
//! target, is fsynced, then renamed over it, so a killed run never leaves a half-written file.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// Writes `bytes` to `path` atomically (temporary file in the same folder, fsync, rename).
/// Creates the parent folder if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    fs::create_dir_all(&parent).map_err(|e| Error::io(&parent, e))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = parent.join(format!(".{name}.tmp.{}", std::process::id()));
    let result = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        fault_point(path);
        fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// Exclusive lock on an output folder: an OS file lock (`flock` on Unix, `LockFileEx` on
/// Windows, via `std::fs::File::try_lock`) on `DIR/.lock`, which also holds the owner's pid for
/// the message. The OS drops the lock when its process ends, however it ends (SIGKILL included),
/// so there are no stale locks to guess about; the file itself stays.
pub struct DirLock {
    file: fs::File,
}

impl DirLock {
    /// Takes the lock or explains who holds it.
    pub fn acquire(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let path = dir.join(".lock");
        let mut file = fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(|e| Error::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => {
                use std::io::{Seek, Write};
                let pid = std::process::id();
                file.set_len(0).and_then(|_| file.seek(std::io::SeekFrom::Start(0))).and_then(|_| writeln!(file, "{pid}")).map_err(|e| Error::io(&path, e))?;
                Ok(DirLock { file })
            }
            Err(fs::TryLockError::WouldBlock) => {
                let holder = fs::read_to_string(&path).ok().map(|s| s.trim().to_string()).filter(|s| !s.is_empty()).unwrap_or_else(|| "unknown".into());
                Err(Error::format(&path, format!("output folder is in use by process {holder} (another ovexp run writing here); wait for it or use another --out")))
            }
            Err(fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
        }
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // closing the file releases the lock; unlock explicitly in case a clone of it lives on
        let _ = self.file.unlock();
    }
}

/// Removes temporary files of [`write_atomic`] (`.NAME.tmp.PID`) left under `dir` (recursively)
/// by processes that died before renaming them; returns how many. Call with the folder locked:
/// then no other process can be writing there, so every temporary that is not this process's is
/// stale (no liveness check, which would need `/proc`).
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let mut removed = 0;
    let Ok(rd) = fs::read_dir(dir) else { return 0 };
    for e in rd.flatten() {
        let p = e.path();
        let name = e.file_name().to_string_lossy().into_owned();
        if p.is_dir() {
            removed += remove_stale_temporaries(&p);
        } else if let Some((_, pid)) = name.strip_prefix('.').and_then(|n| n.rsplit_once(".tmp.")) {
            let ours = pid.parse::<u32>().is_ok_and(|pid| pid == std::process::id());
            if !ours && fs::remove_file(&p).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// Crash-test hook: with `OVEXP_FAULT_ABORT_BEFORE_RENAME=NAME` in the environment the process
/// aborts (as a SIGKILL would end it) right before renaming a fully written temporary file over a
/// file called `NAME` — the worst moment of an atomic write. Used by the crash-safety tests.
fn fault_point(path: &Path) {
    if let Some(name) = std::env::var_os("OVEXP_FAULT_ABORT_BEFORE_RENAME") {
        if path.file_name() == Some(name.as_os_str()) {
            eprintln!("fault injected: aborting before renaming {}", path.display());
            std::process::abort();
        }
    }
}

/// Makes the C allocator keep freed memory for reuse instead of handing it back to the OS
/// (glibc only; a no-op elsewhere). A training step allocates and frees tensors of tens of MB;
/// by default glibc maps each one fresh (`mmap`) and unmaps it on free, so every step pays
/// for zeroing new pages: a third of the crop-720 step, measured. Allocations up to 32 MB (the
/// largest threshold glibc accepts) then come from the heap, and the heap is never trimmed.
/// Returns whether the settings took. Called first thing by the binaries and benches.
pub fn tune_allocator() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes allocator parameters; called before any threads start.
        unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20) == 1 && libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX) == 1 }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// Lower-case hex of `bytes` (digests, checksums).
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Reads a whole file, naming it in the error.
pub fn read(path: &Path) -> Result<Vec<u8>> {
    fs::read(path).map_err(|e| Error::io(path, e))
}

/// Reads a whole UTF-8 text file, naming it in the error.
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read(path)?;
    String::from_utf8(bytes).map_err(|e| Error::format(path, format!("not UTF-8 text: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streamed_items_come_back_in_order_and_the_first_failure_stops_the_rest() {
        let items: Vec<u64> = (0..40).collect();
        for workers in [1, 3] {
            // uneven work: later items often finish first
            let out = stream_in_order(&items, workers, |i, &x| {
                std::thread::sleep(std::time::Duration::from_micros((40 - x) * 50));
                (i, x * 2)
            });
            assert_eq!(out, items.iter().map(|&x| (x as usize, x * 2)).collect::<Vec<_>>());
        }
        let ran = std::sync::atomic::AtomicUsize::new(0);
        let r = try_stream_in_order(&items, 1, |_, &x| {
            ran.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            if x == 5 { Err(format!("item {x}")) } else { Ok(x) }
        });
        assert_eq!(r, Err("item 5".to_string()));
        assert_eq!(ran.load(std::sync::atomic::Ordering::SeqCst), 6, "nothing after the failure starts");
        assert_eq!(try_stream_in_order(&items, 2, |_, &x| Ok::<u64, String>(x + 1)), Ok((1..41).collect()));
        assert!(stream_in_order(&Vec::<u8>::new(), 4, |_, &x| x).is_empty());
    }

    #[test]
    fn write_atomic_replaces_and_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("sub/a.txt");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        let names: Vec<_> = fs::read_dir(p.parent().unwrap()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }
}

/// A stable 64-bit seed from byte strings (SHA-256, length-prefixed parts), independent of
/// platform and thread count.
pub fn hash_seed(parts: &[&[u8]]) -> u64 {
    use sha2::{Digest, Sha256};
    let mut h = Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    u64::from_le_bytes(h.finalize()[..8].try_into().expect("8 bytes"))
}

/// This process's peak resident memory so far (bytes; Linux `VmHWM`), `None` where the
/// system does not say.
pub fn peak_rss_bytes() -> Option<u64> {
    vm_hwm_bytes(&std::fs::read_to_string("/proc/self/status").ok()?)
}

/// The peak resident memory (bytes) a Linux `/proc/<pid>/status` text gives (`VmHWM`), `None`
/// when it has none.
pub fn vm_hwm_bytes(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// [`stream_in_order`] for work that can fail: once an item's `f` returns an error, no item
/// after it starts (those in progress finish); the first error in item order is returned.
pub fn try_stream_in_order<T: Sync, R: Send, E: Send>(items: &[T], workers: usize, f: impl Fn(usize, &T) -> std::result::Result<R, E> + Sync) -> std::result::Result<Vec<R>, E> {
    use std::sync::atomic::{AtomicBool, Ordering};
    let failed = AtomicBool::new(false);
    let results = stream_in_order(items, workers, |i, item| {
        if failed.load(Ordering::SeqCst) {
            return None;
        }
        let r = f(i, item);
        if r.is_err() {
            failed.store(true, Ordering::SeqCst);
        }
        Some(r)
    });
    // items run in order, so every item before the first error ran
    results.into_iter().map_while(|r| r).collect()
}

/// Runs `f(i, &items[i])` for every item on `workers` threads of their own, each taking the
/// next item in order when done with its last, so at most `workers` items are in progress at
/// once (what streams scenes through `generate` and `eval` with bounded memory). The threads
/// are not rayon's: rayon work that `f` starts (episodes in parallel) never picks up another
/// item while it waits. Results come back in item order, whatever the timing.
///
/// # Panics
/// When `f` panics (after every thread has stopped).
pub fn stream_in_order<T: Sync, R: Send>(items: &[T], workers: usize, f: impl Fn(usize, &T) -> R + Sync) -> Vec<R> {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicUsize, Ordering};
    let next = AtomicUsize::new(0);
    let slots: Vec<Mutex<Option<R>>> = items.iter().map(|_| Mutex::new(None)).collect();
    std::thread::scope(|s| {
        for w in 0..workers.clamp(1, items.len().max(1)) {
            std::thread::Builder::new()
                .name(format!("ovexp-stream-{w}"))
                // scene loading recurses through the GLB's node tree: the main thread's stack
                .stack_size(8 << 20)
                .spawn_scoped(s, || {
                    loop {
                        let i = next.fetch_add(1, Ordering::SeqCst);
                        let Some(item) = items.get(i) else { break };
                        let r = f(i, item);
                        *slots[i].lock().expect("a result slot") = Some(r);
                    }
                })
                .expect("spawning a worker thread");
        }
    });
    slots.into_iter().map(|m| m.into_inner().expect("a result slot").expect("every item ran")).collect()
}

/// [`hash_seed`] of one byte string.
pub fn hash64(bytes: &[u8]) -> u64 {
    hash_seed(&[bytes])
}

/// Little-endian `f32` values of a safetensors F32 tensor's bytes.
pub fn f32_from_le(bytes: &[u8]) -> Vec<f32> {
    bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect()
}

/// Safetensors bytes of F32 tensors `(name, shape, values)` with optional metadata.
pub fn f32_safetensors(tensors: &[(&str, Vec<usize>, &[f32])], meta: Option<std::collections::HashMap<String, String>>) -> Vec<u8> {
    let bytes: Vec<Vec<u8>> = tensors.iter().map(|t| t.2.iter().flat_map(|x| x.to_le_bytes()).collect()).collect();
    let raw: Vec<(&str, safetensors::Dtype, Vec<usize>, &[u8])> = tensors.iter().zip(&bytes).map(|(t, b)| (t.0, safetensors::Dtype::F32, t.1.clone(), b.as_slice())).collect();
    safetensors_bytes(&raw, meta)
}

/// Safetensors bytes of tensors of any dtype given as `(name, dtype, shape, little-endian
/// bytes)`, with optional metadata.
///
/// # Panics
/// If a tensor's bytes do not match its dtype and shape (callers build them from the shape).
pub fn safetensors_bytes(tensors: &[(&str, safetensors::Dtype, Vec<usize>, &[u8])], meta: Option<std::collections::HashMap<String, String>>) -> Vec<u8> {
    let views: Vec<(String, safetensors::tensor::TensorView)> =
        tensors.iter().map(|&(name, dtype, ref shape, b)| (name.to_string(), safetensors::tensor::TensorView::new(dtype, shape.clone(), b).expect("shape matches data"))).collect();
    safetensors::serialize(views, meta).expect("serialising in-memory tensors")
}

/// A progress bar on stderr for a long stage (`generate`, `fit`, `eval`): an indicatif bar with
/// ETA on a terminal, a plain line every 5 % otherwise (logs, CI), nothing when disabled.
pub struct StageBar {
    bar: Option<indicatif::ProgressBar>,
    plain: Option<&'static str>,
    unit: String,
    total: u64,
    done: std::sync::atomic::AtomicU64,
}

impl StageBar {
    /// A bar over `total` units (`unit`: "episodes", "steps"); `stage` prefixes the plain lines.
    pub fn new(enabled: bool, stage: &'static str, total: u64, unit: &str) -> Self {
        use std::io::IsTerminal;
        let tty = std::io::stderr().is_terminal();
        let bar = (enabled && tty).then(|| {
            let b = indicatif::ProgressBar::new(total);
            let template = format!("{stage}: {{bar:30}} {{pos}}/{{len}} {unit}  {{msg}}  ETA {{eta}}");
            b.set_style(indicatif::ProgressStyle::with_template(&template).expect("valid template"));
            b
        });
        StageBar { bar, plain: (enabled && !tty).then_some(stage), unit: unit.to_string(), total, done: std::sync::atomic::AtomicU64::new(0) }
    }

    /// Advances by `n` units; `msg` says what the units gave so far (a loss, a rate).
    pub fn inc(&self, n: u64, msg: impl FnOnce() -> String) {
        let after = self.done.fetch_add(n, std::sync::atomic::Ordering::Relaxed) + n;
        if let Some(b) = &self.bar {
            b.set_position(after);
            b.set_message(msg());
        } else if let Some(stage) = self.plain {
            let step = (self.total / 20).max(1);
            if n > 0 && (after / step != (after - n) / step || after == self.total) {
                eprintln!("{stage}: {after}/{} {}, {}", self.total, self.unit, msg());
            }
        }
    }

    /// Prints a line above the bar (or on its own without one).
    pub fn println(&self, line: &str) {
        match &self.bar {
            Some(b) => b.println(line),
            None => eprintln!("{line}"),
        }
    }

    /// Removes the bar from the terminal.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
