//! COLMAP text model: the first byte picks the file (0 `cameras.txt`, 1 `images.txt`,
//! 2 `points3D.txt`, modulo 3), the rest is its text, fed to the parser `read_model` uses.

#![no_main]

use std::path::Path;

use comvs_core::scene::colmap_text::{self, CAMERAS, IMAGES, POINTS};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    // read_model reads with read_to_string: bytes that are not UTF-8 never reach the parsers.
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    let mut problems = Vec::new();
    match which % 3 {
        0 => {
            let cameras = colmap_text::parse_cameras(Path::new(CAMERAS), text, &mut problems);
            std::hint::black_box(cameras);
        }
        1 => {
            let images = colmap_text::parse_images(Path::new(IMAGES), text, &mut problems);
            std::hint::black_box(images);
        }
        _ => {
            let points = colmap_text::parse_points(Path::new(POINTS), text, &mut problems);
            std::hint::black_box(points);
        }
    }
    comvs_fuzz::render(&problems);
});
