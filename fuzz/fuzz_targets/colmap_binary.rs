//! COLMAP binary model: the first byte picks the file (0 `cameras.bin`, 1 `images.bin`,
//! 2 `points3D.bin`, modulo 3), the rest is written as that file (the other two absent) and
//! read with `colmap_binary::read_model`.

#![no_main]

use comvs_core::scene::colmap_binary::{self, CAMERAS, IMAGES, POINTS};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let files = [CAMERAS, IMAGES, POINTS];
    let chosen = files[which as usize % 3];
    for f in files {
        comvs_fuzz::remove_scratch(&format!("bin/{f}"));
    }
    let path = comvs_fuzz::write_scratch(&format!("bin/{chosen}"), rest);
    let (model, problems) = colmap_binary::read_model(path.parent().unwrap());
    std::hint::black_box(model);
    comvs_fuzz::render(&problems);
});
