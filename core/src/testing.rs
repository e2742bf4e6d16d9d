//! Test fixtures shared by every crate's tests (feature `testing`): the bundled sample, copies
//! of a capture in a temporary directory that a test may corrupt, seeded randomness; and for
//! benchmarks, where their ground-truth captures are.

use std::path::{Path, PathBuf};

/// The repository root: the parent of the running test's package directory (cargo sets
/// `CARGO_MANIFEST_DIR` when it runs tests and benches; outside cargo, the directory this
/// crate was compiled in, whose parent is the root too). Read at run time, not compile time:
/// cargo reuses a build directory's artifacts across checkouts of the same sources in other
/// places, and a path compiled into them can name a checkout that is gone.
pub fn repo_root() -> PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// The capture a benchmark names: a directory PATH, or NAME inside `$COMVS_DATASETS`
/// (default: `../shared/datasets` beside the repository). Benchmarks only — tests use the
/// bundled sample and scenes they generate, so a clone on its own passes them.
///
/// A benchmark capture is a capture (`images/`, `sparse/0/` or `transforms.json`, optional
/// `masks/`) plus ground truth for scoring: `gt/mesh.ply` (the surface in the cameras' frame),
/// `gt/depth/NAME.png` (16-bit depth along the optical axis, `value / depth_scale`, 0 = none)
/// and `meta.json` with `kind` (`object` or `aerial`) and `depth_scale`.
pub fn bench_dataset(name_or_path: &str) -> PathBuf {
    let p = PathBuf::from(name_or_path);
    if p.is_dir() {
        return p;
    }
    let base = std::env::var_os("COMVS_DATASETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/datasets"));
    let p = base.join(name_or_path);
    assert!(
        p.is_dir(),
        "dataset {} not found: pass a capture directory or set COMVS_DATASETS",
        p.display()
    );
    p
}

pub fn sample() -> PathBuf {
    repo_root().join("samples/bunny-small")
}

/// A writable copy of `src` (a capture directory) in a fresh temporary directory.
pub fn copy_capture(src: &Path) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    copy_dir(src, dir.path());
    dir
}

fn copy_dir(src: &Path, dst: &Path) {
    std::fs::create_dir_all(dst).unwrap();
    for e in std::fs::read_dir(src).unwrap() {
        let e = e.unwrap();
        let to = dst.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &to);
        } else {
            std::fs::copy(e.path(), &to).unwrap();
            let mut perm = std::fs::metadata(&to).unwrap().permissions();
            #[allow(clippy::permissions_set_readonly_false)]
            perm.set_readonly(false);
            std::fs::set_permissions(&to, perm).unwrap();
        }
    }
}

/// Replaces the first occurrence of `from` on line `line` (1-based) of `path`.
pub fn edit_line(path: &Path, line: usize, f: impl FnOnce(&str) -> String) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    lines[line - 1] = f(&lines[line - 1]);
    std::fs::write(path, lines.join("\n") + "\n").unwrap();
}

/// 1-based line number of the first data line of `path` whose first field is `id`.
pub fn line_of_id(path: &Path, id: &str) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .position(|l| !l.starts_with('#') && l.split_whitespace().next() == Some(id))
        .expect("id not found")
        + 1
}

/// Seeded random test inputs (SplitMix64).
pub use crate::random::Rng;

/// A PNG declaring `w`×`h` RGB8 with almost no pixel data: a tiny file that claims a huge
/// image.
pub fn png_header_only(w: u32, h: u32) -> Vec<u8> {
    fn crc32(bytes: &[u8]) -> u32 {
        let mut c = 0xffff_ffffu32;
        for &b in bytes {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    0xedb8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
        }
        !c
    }
    let chunk = |kind: &[u8], data: &[u8]| {
        let mut out = (data.len() as u32).to_be_bytes().to_vec();
        let mut body = kind.to_vec();
        body.extend(data);
        out.extend(&body);
        out.extend(crc32(&body).to_be_bytes());
        out
    };
    let mut ihdr = w.to_be_bytes().to_vec();
    ihdr.extend(h.to_be_bytes());
    ihdr.extend([8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    png.extend(chunk(b"IHDR", &ihdr));
    // A few bytes of pixel data: the decoder reads the header up to here.
    png.extend(chunk(
        b"IDAT",
        &[0x78, 0x9c, 0x03, 0x00, 0x00, 0x00, 0x00, 0x01],
    ));
    png.extend(chunk(b"IEND", &[]));
    png
}

/// Installs pinned npm packages once into `target/NAME` (the build directory of the running
/// test, shared by later runs) and returns that directory; tests run Node.js scripts that
/// `require` from it (the glTF validator, three.js, playwright-core). Panics without npm.
pub fn npm_packages(name: &str, packages: &[&str]) -> PathBuf {
    // target/<profile>/deps/this-test → target/NAME
    let exe = std::env::current_exe().unwrap();
    let dir = exe.ancestors().nth(3).unwrap().join(name);
    let stamp = dir.join("installed.txt");
    let want = packages.join("\n");
    if std::fs::read_to_string(&stamp).ok().as_deref() != Some(want.as_str()) {
        std::fs::create_dir_all(&dir).unwrap();
        let status = std::process::Command::new("npm")
            .args(["install", "--no-audit", "--no-fund", "--prefix"])
            .arg(&dir)
            .args(packages)
            .status()
            .expect("npm (Node.js) is needed for this test");
        assert!(status.success(), "npm install {packages:?} failed");
        std::fs::write(&stamp, want).unwrap();
    }
    dir
}

/// The pinned browser driver the browser tests use with Debian's Chromium.
pub const PLAYWRIGHT: &str = "playwright-core@1.66.0";

/// Debian's Chromium (`$CHROMIUM` overrides), or None when it is not installed — the browser
/// tests then say so and skip (`.ci/run` installs it).
pub fn chromium() -> Option<PathBuf> {
    let path = PathBuf::from(std::env::var_os("CHROMIUM").unwrap_or("/usr/bin/chromium".into()));
    path.exists().then_some(path)
}

/// Runs `colmap ARGS` headless (Qt offscreen) for a test that checks against COLMAP itself.
/// `None`, after saying so, where COLMAP is not installed (CI installs it: `.ci/run`); a run
/// that fails panics with its output.
pub fn run_colmap<I, S>(args: I) -> Option<std::process::Output>
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let run = std::process::Command::new("colmap")
        .args(args)
        .env("QT_QPA_PLATFORM", "offscreen")
        .output();
    match run {
        Ok(o) => {
            assert!(
                o.status.success(),
                "colmap failed:\n{}\n{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            Some(o)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            eprintln!("skipped: `colmap` is not installed (apt-get install colmap)");
            None
        }
        Err(e) => panic!("colmap: {e}"),
    }
}
