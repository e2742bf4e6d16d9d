//! 3DGS PLY, read with `splat::gaussians::Gaussians::read_ply` (needs `--features worker`).

#![no_main]

use comvs_worker::splat::gaussians::Gaussians;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = comvs_fuzz::write_scratch("splats.ply", data);
    match Gaussians::read_ply(&path) {
        Ok(g) => {
            assert!(g.sh_degree <= 3);
            assert_eq!(g.data.len() % g.stride(), 0);
        }
        Err(e) => comvs_fuzz::render([e]),
    }
});
