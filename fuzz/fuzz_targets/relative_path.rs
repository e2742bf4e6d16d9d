//! Outside relative paths: `paths::check_relative_path`, asserting what it promises for every
//! path it accepts (relative, no `.`/`..`/empty components, no backslash or control
//! character, length limits) and that joining it to a base stays under the base lexically.

#![no_main]

use std::path::{Component, Path};

use comvs_core::paths::{MAX_COMPONENT_BYTES, MAX_PATH_BYTES, check_relative_path, join_inside};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(p) = std::str::from_utf8(data) else {
        return;
    };
    let base = Path::new("/data/jobs/j1/input");
    let accepted = check_relative_path(p).is_ok();
    assert_eq!(accepted, join_inside(base, p).is_ok(), "{p:?}");
    if !accepted {
        return;
    }
    assert!(!p.is_empty() && p.len() <= MAX_PATH_BYTES, "{p:?}");
    assert!(!p.contains('\0') && !p.contains('\\'), "{p:?}");
    assert!(!p.chars().any(char::is_control), "{p:?}");
    assert!(Path::new(p).is_relative(), "{p:?}");
    for part in p.split('/') {
        assert!(!part.is_empty() && part != "." && part != "..", "{p:?}");
        assert!(part.len() <= MAX_COMPONENT_BYTES, "{p:?}");
    }
    for c in Path::new(p).components() {
        assert!(matches!(c, Component::Normal(_)), "{p:?}: component {c:?}");
    }
    let joined = join_inside(base, p).unwrap();
    assert!(joined.starts_with(base), "{p:?} → {}", joined.display());
    assert!(
        joined
            .components()
            .all(|c| !matches!(c, Component::ParentDir | Component::CurDir)),
        "{p:?} → {}",
        joined.display()
    );
    assert_eq!(
        joined.components().count(),
        base.components().count() + p.split('/').count(),
        "{p:?} → {}",
        joined.display()
    );
});
