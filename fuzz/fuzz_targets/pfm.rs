//! PFM depth, normal and confidence maps: `formats::pfm::parse_pfm`.

#![no_main]

use comvs_core::formats::pfm::parse_pfm;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(p) = parse_pfm(data) {
        let n = p.width as usize * p.height as usize * p.channels;
        assert_eq!(p.data.len(), n);
        assert!(p.channels == 1 || p.channels == 3);
    }
});
