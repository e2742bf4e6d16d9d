//! Relative paths that come from outside — image names in a model, file paths in an upload or a
//! lease — checked once, the same way on the CLI, the server and the worker, before they are
//! joined to a directory. A checked path cannot name anything outside the directory it is
//! joined to (no absolute paths, no `..`), so neither reading an input nor writing an output
//! derived from an input name can touch another file.

use std::path::{Path, PathBuf};

/// The longest relative path accepted, in bytes.
pub const MAX_PATH_BYTES: usize = 512;
/// The longest path component accepted, in bytes (NAME_MAX on Linux and macOS).
pub const MAX_COMPONENT_BYTES: usize = 255;

/// Why a relative path was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PathProblem {
    #[error("empty")]
    Empty,
    #[error("longer than {MAX_PATH_BYTES} bytes")]
    TooLong,
    #[error("component {0:?} is longer than {MAX_COMPONENT_BYTES} bytes")]
    ComponentTooLong(String),
    #[error("must be relative (no leading '/' or drive letter)")]
    Absolute,
    #[error("backslashes and control characters are not allowed")]
    BadCharacter,
    #[error("empty path component ('//' or trailing '/')")]
    EmptyComponent,
    #[error("'.' and '..' components are not allowed")]
    DotComponent,
}

/// Checks a `/`-separated relative path: not empty, at most [`MAX_PATH_BYTES`], no leading
/// `/` or Windows drive prefix, no backslashes or control characters, and no empty, `.` or
/// `..` components, each component at most [`MAX_COMPONENT_BYTES`].
pub fn check_relative_path(path: &str) -> Result<(), PathProblem> {
    if path.is_empty() {
        return Err(PathProblem::Empty);
    }
    if path.len() > MAX_PATH_BYTES {
        return Err(PathProblem::TooLong);
    }
    if path.starts_with('/') || has_drive_prefix(path) {
        return Err(PathProblem::Absolute);
    }
    if path.chars().any(|c| c == '\\' || c.is_control()) {
        return Err(PathProblem::BadCharacter);
    }
    for part in path.split('/') {
        match part {
            "" => return Err(PathProblem::EmptyComponent),
            "." | ".." => return Err(PathProblem::DotComponent),
            p if p.len() > MAX_COMPONENT_BYTES => {
                return Err(PathProblem::ComponentTooLong(
                    p.chars().take(24).collect::<String>() + "…",
                ));
            }
            _ => {}
        }
    }
    Ok(())
}

/// `C:` and the like: absolute on Windows, and never a sensible capture file name.
fn has_drive_prefix(path: &str) -> bool {
    let b = path.as_bytes();
    b.len() >= 2 && b[0].is_ascii_alphabetic() && b[1] == b':'
}

/// `base/rel` after [`check_relative_path`]: the only way an outside name becomes a path.
pub fn join_inside(base: &Path, rel: &str) -> Result<PathBuf, PathProblem> {
    check_relative_path(rel)?;
    Ok(base.join(rel))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_are_checked() {
        for ok in [
            "images/0001.png",
            "sparse/0/cameras.txt",
            "a b/c-d_e.JPG",
            "x..y",
            "..x",
            "é/ü.png",
        ] {
            assert_eq!(check_relative_path(ok), Ok(()), "{ok}");
        }
        let long_component = "a".repeat(256);
        let long_path = ["abc"; 130].join("/");
        for (bad, why) in [
            ("", PathProblem::Empty),
            ("/etc/passwd", PathProblem::Absolute),
            ("C:/x.png", PathProblem::Absolute),
            ("c:x.png", PathProblem::Absolute),
            ("../x", PathProblem::DotComponent),
            ("a/../b", PathProblem::DotComponent),
            (
                "../../../../../../../../etc/passwd",
                PathProblem::DotComponent,
            ),
            ("a/./b", PathProblem::DotComponent),
            ("./a", PathProblem::DotComponent),
            (".", PathProblem::DotComponent),
            ("..", PathProblem::DotComponent),
            ("a//b", PathProblem::EmptyComponent),
            ("a/", PathProblem::EmptyComponent),
            ("a\\b", PathProblem::BadCharacter),
            ("..\\x", PathProblem::BadCharacter),
            ("a\0b", PathProblem::BadCharacter),
            ("a\nb", PathProblem::BadCharacter),
            (long_path.as_str(), PathProblem::TooLong),
        ] {
            assert_eq!(check_relative_path(bad), Err(why), "{bad:?}");
        }
        assert!(matches!(
            check_relative_path(&long_component),
            Err(PathProblem::ComponentTooLong(_))
        ));
        assert!(check_relative_path(&"a".repeat(255)).is_ok());
    }

    #[test]
    fn joined_paths_stay_inside() {
        let base = Path::new("/data/job/input");
        assert_eq!(
            join_inside(base, "images/a.png").unwrap(),
            base.join("images/a.png")
        );
        for bad in ["/etc/passwd", "../../x", "images/../../x"] {
            assert!(join_inside(base, bad).is_err(), "{bad}");
        }
    }
}
