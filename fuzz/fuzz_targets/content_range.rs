//! Upload `Content-Range` headers: `api::upload::parse_content_range` (needs
//! `--features server`), with the invariants the upload handler relies on.

#![no_main]

use comvs_server::api::upload::parse_content_range;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // Header values reach the parser through HeaderValue::to_str: visible ASCII only.
    let Ok(s) = std::str::from_utf8(data) else {
        return;
    };
    if let Some((start, total)) = parse_content_range(s) {
        assert!(start <= total, "{s:?} → start {start} > total {total}");
        let rest = s.strip_prefix("bytes ").expect("accepted without 'bytes '");
        if start < total {
            // A real range START-END: END is inside the file.
            let (range, _) = rest.split_once('/').unwrap();
            let (_, end) = range.split_once('-').unwrap();
            let end: u64 = end.parse().unwrap();
            assert!(start <= end && end < total, "{s:?}");
        } else {
            assert!(rest.starts_with("*/"), "{s:?}: empty range but not '*'");
        }
    }
});
