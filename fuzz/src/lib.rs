//! Helpers shared by the fuzz targets.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A directory of this fuzzing process for readers that only take paths: under `/dev/shm`
/// (memory, so writing an input per execution is cheap) when it exists, else the temp dir.
pub fn scratch_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let base = Path::new("/dev/shm");
        let base = if base.is_dir() {
            base.to_path_buf()
        } else {
            std::env::temp_dir()
        };
        remove_stale(&base);
        let dir = base.join(format!("{PREFIX}{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    })
}

const PREFIX: &str = "comvs-fuzz-";

/// Removes the scratch dirs of fuzzing processes that have ended (libFuzzer exits without
/// running destructors, so each process leaves its own behind).
fn remove_stale(base: &Path) {
    let Ok(entries) = std::fs::read_dir(base) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(pid) = name.to_str().and_then(|n| n.strip_prefix(PREFIX)) else {
            continue;
        };
        if pid.parse::<u32>().is_ok() && !Path::new("/proc").join(pid).exists() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// Writes `bytes` to `name` in the scratch dir (replacing what was there) and returns its path.
pub fn write_scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let path = scratch_dir().join(name);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).expect("scratch subdir");
    }
    std::fs::write(&path, bytes).expect("write scratch file");
    path
}

/// Removes `name` from the scratch dir if it is there.
pub fn remove_scratch(name: &str) {
    let _ = std::fs::remove_file(scratch_dir().join(name));
}

/// Formats every item, so the `Display` code of problems and errors runs too.
pub fn render<T: std::fmt::Display>(items: impl IntoIterator<Item = T>) {
    for item in items {
        std::hint::black_box(item.to_string());
    }
}
