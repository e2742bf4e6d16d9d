//! Filtering and fusion on a synthetic plane: every fused point lies on it, sees at least
//! three views, and has the plane's normal; the files round-trip.

mod common;

use comvs_core::data::point_cloud::read_visibility;
use comvs_core::options::PatchMatchOptions;
use comvs_worker::mvs::filter::filter_maps;
use comvs_worker::mvs::fusion::fuse;
use comvs_worker::mvs::patchmatch::PatchMatch;

#[test]
fn fused_points_lie_on_the_plane_with_visibility() {
    let gpu = common::gpu();
    let pm = PatchMatch::new(gpu).unwrap();
    let opts = PatchMatchOptions {
        sub_levels: 1,
        iterations: 4,
        geometric_iterations: 1,
        ..PatchMatchOptions::paper()
    };
    let views = common::plane_views(&pm, &opts, 2.0, 4);
    let mut maps = pm.run(&views, &opts, &mut |_, _, _| {}).unwrap();
    let geoms: Vec<_> = views.iter().map(|v| v.geometry).collect();
    let sources: Vec<Vec<usize>> = views.iter().map(|v| v.sources.clone()).collect();
    let masks = vec![None; views.len()];
    let ranges: Vec<_> = views.iter().map(|v| v.depth_range).collect();
    let stats = filter_maps(&mut maps, &geoms, &sources, &masks, &ranges, &opts.filter);
    for s in &stats {
        assert!(s.kept > s.pixels / 3, "{s:?}");
    }
    let rgb: Vec<&[u8]> = views.iter().map(|v| &v.rgb[..]).collect();
    let cloud = fuse(&maps, &geoms, &rgb, &sources, &opts.fusion);
    assert!(cloud.len() > 3000, "{} points", cloud.len());
    for i in 0..cloud.len() {
        assert!(
            cloud.visibility[i].len() >= 3 && cloud.visibility[i].windows(2).all(|w| w[0] < w[1])
        );
        // The plane faces the cameras: its normal is −z in the world.
        assert!(cloud.normals[i][2] < -0.95, "normal {:?}", cloud.normals[i]);
        assert!((0.0..=1.0).contains(&cloud.confidence[i]));
    }
    // Nearly all points are within 0.5 % of the depth; the rare others (at the image borders,
    // where windows are clamped) within a few percent.
    let within = |tol: f32| {
        cloud
            .positions
            .iter()
            .filter(|p| (p[2] - 2.0).abs() < tol * 2.0)
            .count() as f64
            / cloud.len() as f64
    };
    assert!(within(0.005) > 0.95, "{:.3} within 0.5 %", within(0.005));
    assert!(within(0.03) > 0.995, "{:.4} within 3 %", within(0.03));

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("fused.ply");
    cloud.write_fused(&path).unwrap();
    assert_eq!(
        read_visibility(&dir.path().join("fused.ply.vis")).unwrap(),
        cloud.visibility
    );
    let bytes = std::fs::read(&path).unwrap();
    let header_end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .unwrap()
        + 11;
    let header = String::from_utf8_lossy(&bytes[..header_end]);
    assert!(header.contains(&format!("element vertex {}", cloud.len())));
    assert_eq!(bytes.len() - header_end, cloud.len() * 27);
}
