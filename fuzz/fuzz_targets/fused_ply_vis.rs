//! Fused points: the first byte picks the file (even: `fused.ply`, odd: `fused.ply.vis`), the
//! rest is its bytes. The PLY goes through `PointCloud::read_ply` (the path the mesher and the
//! pipeline use) and through `PlyFile::parse` with every element's rows read (faces and other
//! list properties included); the sidecar through `parse_visibility`.

#![no_main]

use std::path::Path;

use comvs_core::data::point_cloud::{self, PointCloud};
use comvs_core::formats::ply::PlyFile;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    if which % 2 == 1 {
        std::hint::black_box(point_cloud::parse_visibility(rest));
        return;
    }
    let path = comvs_fuzz::write_scratch("fused.ply", rest);
    match PointCloud::read_ply(&path) {
        Ok(cloud) => {
            let n = cloud.len();
            assert!(cloud.normals.is_empty() || cloud.normals.len() == n);
            assert!(cloud.colors.is_empty() || cloud.colors.len() == n);
        }
        Err(e) => comvs_fuzz::render([e]),
    }
    if let Ok(file) = PlyFile::parse(Path::new("fused.ply"), rest.to_vec()) {
        let names: Vec<String> = file.elements.iter().map(|e| e.name.clone()).collect();
        for name in names {
            let r = file.rows(&name, |_, row| {
                std::hint::black_box(row);
                Ok(())
            });
            if let Err(e) = r {
                comvs_fuzz::render([e]);
            }
        }
    }
});
