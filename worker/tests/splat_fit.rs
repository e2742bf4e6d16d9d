//! End-to-end check of forward + backward: random Gaussians fitted with Adam to a view of the
//! bundled sample (shrunk to 64×48) reach PSNR ≥ 25 dB; and the fitted splats
//! survive a 3DGS PLY round trip.

mod splat_scene;

use comvs_core::testing::sample;
use comvs_worker::splat::Gaussians;
use comvs_worker::splat::Rasterizer;
use comvs_worker::splat::fit::{FitOptions, fit_image, load_image};
use splat_scene::gpu;

#[test]
fn fitting_an_image_reaches_25_db() {
    let path = sample().join("images/0000.png");
    let (target, w, h) = load_image(&path, Some(64)).unwrap();
    assert_eq!((w, h), (64, 48));
    let r = Rasterizer::new(gpu()).unwrap();
    let options = FitOptions {
        iterations: 200,
        splats: 400,
        ..Default::default()
    };
    let result = fit_image(gpu(), &r, &target, (w, h), &options).unwrap();
    let first = result.psnr_curve[0];
    eprintln!(
        "fit 64x48, 400 splats, 200 iterations: PSNR {first:.2} -> {:.2} dB in {:.1} s",
        result.psnr, result.seconds
    );
    assert!(result.psnr >= 25.0, "PSNR {:.2} dB", result.psnr);
    assert!(
        result.psnr > first + 3.0,
        "the fit barely moved: {first:.2} -> {:.2}",
        result.psnr
    );

    let dir = tempfile::tempdir().unwrap();
    let ply = dir.path().join("splats.ply");
    result.gaussians.write_ply(&ply).unwrap();
    assert_eq!(Gaussians::read_ply(&ply).unwrap(), result.gaussians);
}

#[test]
fn ply_round_trip_keeps_every_sh_degree() {
    let cam = splat_scene::camera();
    let dir = tempfile::tempdir().unwrap();
    for deg in 0..=3 {
        let g = splat_scene::scene(
            &mut comvs_core::testing::Rng::new(30 + deg as u64),
            &cam,
            7,
            deg,
        );
        let ply = dir.path().join(format!("d{deg}.ply"));
        g.write_ply(&ply).unwrap();
        let text = std::fs::read(&ply).unwrap();
        let header = String::from_utf8_lossy(&text[..text.len().min(2000)]).to_string();
        assert!(
            header.contains("property float f_dc_0") && header.contains("property float rot_3")
        );
        assert_eq!(
            header.matches("f_rest_").count(),
            3 * ((deg as usize + 1).pow(2) - 1)
        );
        assert_eq!(Gaussians::read_ply(&ply).unwrap(), g, "degree {deg}");
    }
}
