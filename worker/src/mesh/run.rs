//! The meshing stage end to end: read fused points with visibility (ours or COLMAP's
//! `fused.ply` + `fused.ply.vis`), thin, graph cut (or the TSDF baseline), clean, and write
//! `mesh.glb`, `mesh.ply` and `metrics.json`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use comvs_core::data::point_cloud::{
    confidence_path, read_confidence, read_visibility, visibility_path,
};
use comvs_core::data::{DepthMap, PointCloud, depth_path};
use comvs_core::formats::pfm::read_pfm;
use comvs_core::formats::ply::PlyError;
use comvs_core::options::{MeshMethod, MeshOptions, OptionError, Validate};
use comvs_core::scene::{Capture, ViewGeometry};
use serde::Serialize;
use tracing::info;

use super::Mesh;
use super::clean::{CleanStats, Support, clean};
use super::graphcut::{GraphCutError, GraphCutStats, graph_cut};
use super::simplify::{SimplifyStats, simplify};
use super::thin::thin;
use super::tsdf::{TsdfStats, tsdf_mesh};
use crate::export::gltf;

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error(transparent)]
    Options(#[from] OptionError),
    #[error(transparent)]
    Ply(#[from] PlyError),
    #[error(
        "{}: no visibility sidecar: the graph cut needs the views that see each point \
         (COLMAP's fused.ply.vis format, written by `comvs mvs`); use --method tsdf with depth maps instead",
        path.display()
    )]
    MissingVisibility { path: PathBuf },
    #[error("{}: {message}", path.display())]
    BadVisibility { path: PathBuf, message: String },
    #[error("{}: vertex {index} has non-finite coordinates {point:?}", path.display())]
    NonFinite {
        path: PathBuf,
        index: usize,
        point: [f32; 3],
    },
    #[error("{}: {count} points; meshing needs at least 4", path.display())]
    TooFewPoints { path: PathBuf, count: usize },
    #[error(transparent)]
    GraphCut(#[from] GraphCutError),
    #[error("no depth maps in {}: the TSDF baseline integrates DIR/depth/*.depth.pfm from `comvs mvs`", dir.display())]
    NoDepthMaps { dir: PathBuf },
    #[error("{}: {message}", path.display())]
    DepthMap { path: PathBuf, message: String },
    #[error("cannot write {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl MeshError {
    /// Whether the input (points, depth maps, options) is at fault, so another attempt
    /// cannot succeed; failing to write the outputs or to read an existing file is not.
    pub fn is_bad_input(&self) -> bool {
        match self {
            MeshError::Io { .. } => false,
            MeshError::Ply(PlyError::Io { source, .. }) => {
                source.kind() == std::io::ErrorKind::NotFound
            }
            _ => true,
        }
    }
}

/// Reads `points`, `points.vis` and, when it holds one value a point, `points.conf` (else
/// every confidence is 1). Visibility indexes images by their position in a model
/// file: the capture's, or — when the points sit in a COLMAP dense workspace (`DIR/sparse/`
/// beside `DIR/fused.ply`, as `image_undistorter` lays it out) — that workspace's, whose
/// order COLMAP may have written differently; such indices are mapped to the capture's
/// views by image name.
pub fn load_points(points: &Path, capture: &Capture) -> Result<PointCloud, MeshError> {
    let views = capture.images.len();
    let mut cloud = PointCloud::read_ply(points)?;
    if let Some((index, p)) = cloud
        .positions
        .iter()
        .enumerate()
        .find(|(_, p)| p.iter().any(|c| !c.is_finite()))
    {
        return Err(MeshError::NonFinite {
            path: points.to_path_buf(),
            index,
            point: *p,
        });
    }
    if cloud.len() < 4 {
        return Err(MeshError::TooFewPoints {
            path: points.to_path_buf(),
            count: cloud.len(),
        });
    }
    let vis_path = visibility_path(points);
    if !vis_path.exists() {
        return Err(MeshError::MissingVisibility { path: vis_path });
    }
    let visibility = read_visibility(&vis_path).map_err(|e| MeshError::BadVisibility {
        path: vis_path.clone(),
        message: e.to_string(),
    })?;
    if visibility.len() != cloud.len() {
        return Err(MeshError::BadVisibility {
            path: vis_path,
            message: format!(
                "{} visibility lists for {} points",
                visibility.len(),
                cloud.len()
            ),
        });
    }
    let order = workspace_order(points, capture)?;
    let (limit, whose) = match &order {
        Some((_, model, n)) => (*n, format!("the workspace model {} has", model.display())),
        None => (views, "the capture has".to_owned()),
    };
    if let Some((i, v)) = visibility
        .iter()
        .enumerate()
        .find_map(|(i, l)| l.iter().find(|&&v| v as usize >= limit).map(|&v| (i, v)))
    {
        return Err(MeshError::BadVisibility {
            path: vis_path,
            message: format!("point {i} names image index {v}, but {whose} {limit} images"),
        });
    }
    let mut visibility = visibility;
    if let Some((to_capture, model, _)) = order {
        info!(
            "{}: visibility indices follow the image order of {}; mapped to the capture's by name",
            vis_path.display(),
            model.display()
        );
        for list in &mut visibility {
            for v in list.iter_mut() {
                *v = to_capture[*v as usize];
            }
            list.sort_unstable();
            list.dedup();
        }
    }
    if cloud.colors.is_empty() {
        cloud.colors = vec![[200; 3]; cloud.len()];
    }
    cloud.confidence = match read_confidence(&confidence_path(points)) {
        Ok(c) if c.len() == cloud.len() => c,
        _ => vec![1.0; cloud.len()],
    };
    cloud.visibility = visibility;
    Ok(cloud)
}

/// When `points` sits in a COLMAP dense workspace whose model lists the images in another
/// order than the capture: for each position in that model, the capture's view index; the
/// model's path; its image count. `None` when there is no such model or its order is the
/// capture's.
#[allow(clippy::type_complexity)]
fn workspace_order(
    points: &Path,
    capture: &Capture,
) -> Result<Option<(Vec<u32>, PathBuf, usize)>, MeshError> {
    use comvs_core::scene::{colmap_binary, colmap_text};
    let Some(sparse) = points.parent().map(|d| d.join("sparse")) else {
        return Ok(None);
    };
    let (model, problems) = if sparse.join(colmap_binary::IMAGES).is_file() {
        colmap_binary::read_model(&sparse)
    } else if sparse.join(colmap_text::IMAGES).is_file() {
        colmap_text::read_model(&sparse)
    } else {
        return Ok(None);
    };
    let bad = |message: String| MeshError::BadVisibility {
        path: sparse.clone(),
        message,
    };
    if let Some(p) = problems.first() {
        return Err(bad(format!(
            "the workspace model beside the points is unreadable: {p}"
        )));
    }
    let index: std::collections::HashMap<&str, u32> = capture
        .images
        .iter()
        .enumerate()
        .map(|(i, im)| (im.name.as_str(), i as u32))
        .collect();
    let to_capture = model
        .images
        .iter()
        .map(|im| {
            index.get(im.name.as_str()).copied().ok_or_else(|| {
                bad(format!(
                    "the workspace model names image {:?}, which the capture lacks; mesh with \
                     the workspace as the capture",
                    im.name
                ))
            })
        })
        .collect::<Result<Vec<u32>, MeshError>>()?;
    let n = to_capture.len();
    if to_capture.iter().enumerate().all(|(i, &c)| i as u32 == c) {
        return Ok(None);
    }
    Ok(Some((to_capture, sparse, n)))
}

/// Reads `DIR/NAME.depth.pfm` (+ normals) for every view; views without a map get none.
pub fn load_depth_maps(
    dir: &Path,
    capture: &Capture,
    views: &[ViewGeometry],
) -> Result<Vec<Option<DepthMap>>, MeshError> {
    let mut maps = Vec::with_capacity(views.len());
    for (img, g) in capture.images.iter().zip(views) {
        let path = depth_path(dir, &img.name);
        if !path.exists() {
            maps.push(None);
            continue;
        }
        let bad = |message: String| MeshError::DepthMap {
            path: path.clone(),
            message,
        };
        let pfm = read_pfm(&path).map_err(|e| bad(e.to_string()))?;
        let (w, h, c) = (pfm.width, pfm.height, pfm.channels);
        if c != 1 || (w, h) != (g.width, g.height) {
            return Err(bad(format!(
                "{w}x{h}x{c}, expected {}x{}x1 (pass the --max-size the maps were made with)",
                g.width, g.height
            )));
        }
        let mut m = DepthMap::empty(w, h);
        m.depth = pfm
            .data
            .into_iter()
            .map(|d| if d.is_finite() && d > 0.0 { d } else { 0.0 })
            .collect();
        m.cost.iter_mut().for_each(|c| *c = 0.0);
        maps.push(Some(m));
    }
    if maps.iter().all(Option::is_none) {
        return Err(MeshError::NoDepthMaps {
            dir: dir.to_path_buf(),
        });
    }
    Ok(maps)
}

#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct MeshMetrics {
    pub method: MeshMethod,
    pub points_in: usize,
    pub vertices_after_merge: usize,
    pub tetrahedra: usize,
    pub faces_raw: usize,
    pub faces: usize,
    pub vertices: usize,
    pub timings: MeshTimings,
    pub peak_memory_bytes: u64,
    pub graphcut: Option<GraphCutStats>,
    pub tsdf: Option<TsdfStats>,
    pub clean: CleanStats,
    /// The face budget's simplification, when `max_faces` set one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simplify: Option<SimplifyStats>,
    pub options: MeshOptions,
}

impl MeshMetrics {
    /// The one-line summary `comvs mesh` and `comvs reconstruct` print.
    pub fn summary(&self) -> String {
        let memory = self.peak_memory_bytes / (1 << 20);
        let line = match &self.tsdf {
            // The TSDF integrates depth maps: there are no points, merges or tetrahedra.
            Some(t) => format!(
                "TSDF at voxel {:.*} ({} voxels) -> {} faces, {} vertices in {:.1} s (peak memory {} MB)",
                // Three significant digits, whatever the scene's scale.
                (2.0 - t.voxel_size.log10().floor()).clamp(0.0, 17.0) as usize,
                t.voxel_size,
                t.voxels,
                self.faces,
                self.vertices,
                self.timings.total_s,
                memory
            ),
            None => format!(
                "{} points -> {} after merging, {} tetrahedra, {} faces, {} vertices in {:.1} s (peak memory {} MB)",
                self.points_in,
                self.vertices_after_merge,
                self.tetrahedra,
                self.faces,
                self.vertices,
                self.timings.total_s,
                memory
            ),
        };
        SimplifyStats::append_to(line, self.simplify.as_ref())
    }
}

#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct MeshTimings {
    pub load_s: f64,
    pub thin_s: f64,
    pub delaunay_s: f64,
    pub rays_s: f64,
    pub maxflow_s: f64,
    pub tsdf_s: f64,
    pub clean_s: f64,
    pub write_s: f64,
    pub total_s: f64,
}

/// Peak resident memory of this process (Linux `VmHWM`), 0 where unknown.
pub fn peak_memory_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|k| k.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// Meshes `points` (graph cut) or the depth maps in `depth_dir` (TSDF) and writes the results.
pub fn run(
    capture: &Capture,
    points: &Path,
    depth_dir: Option<&Path>,
    opts: &MeshOptions,
    out: &Path,
) -> Result<(Mesh, MeshMetrics), MeshError> {
    opts.validate()?;
    let t0 = Instant::now();
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| MeshError::Io { path, source }
    };
    let views = capture.views(opts.max_size);
    let mut timings = MeshTimings {
        load_s: 0.0,
        thin_s: 0.0,
        delaunay_s: 0.0,
        rays_s: 0.0,
        maxflow_s: 0.0,
        tsdf_s: 0.0,
        clean_s: 0.0,
        write_s: 0.0,
        total_s: 0.0,
    };
    // The graph cut's input samples and σ, for the cleaning's support test.
    let mut support_points: Option<(Vec<[f32; 3]>, f64)> = None;
    let (mut mesh, points_in, merged, tetrahedra, gc_stats, tsdf_stats) = match opts.method {
        MeshMethod::Graphcut => {
            let input = load_points(points, capture)?;
            timings.load_s = t0.elapsed().as_secs_f64();
            let t = Instant::now();
            let thinned = thin(
                &input.positions,
                &input.colors,
                &input.visibility,
                &views,
                opts.merge_px,
                opts.merge_relative_depth,
            );
            timings.thin_s = t.elapsed().as_secs_f64();
            let centres: Vec<[f64; 3]> = views.iter().map(|v| v.pose.centre()).collect();
            let (mesh, stats) = graph_cut(
                &thinned.positions,
                &thinned.colors,
                &thinned.visibility,
                &centres,
                &opts.graphcut,
            )?;
            timings.delaunay_s = stats.delaunay_s;
            timings.rays_s = stats.rays_s;
            timings.maxflow_s = stats.maxflow_s;
            let points_in = input.positions.len();
            support_points = Some((input.positions, stats.sigma));
            (
                mesh,
                points_in,
                thinned.positions.len(),
                stats.tetrahedra,
                Some(stats),
                None,
            )
        }
        MeshMethod::Tsdf => {
            let default_dir = points.parent().unwrap_or(Path::new(".")).join("depth");
            let dir = depth_dir.unwrap_or(&default_dir);
            let maps = load_depth_maps(dir, capture, &views)?;
            timings.load_s = t0.elapsed().as_secs_f64();
            let rgb: Vec<Option<Vec<u8>>> = (0..views.len())
                .map(|i| {
                    if maps[i].is_some() {
                        capture.load_view(i, opts.max_size).ok().map(|v| v.rgb)
                    } else {
                        None
                    }
                })
                .collect();
            let t = Instant::now();
            let (mesh, stats) = tsdf_mesh(&maps, &views, &rgb, &opts.tsdf);
            timings.tsdf_s = t.elapsed().as_secs_f64();
            (mesh, 0, 0, 0, None, Some(stats))
        }
    };
    let faces_raw = mesh.triangles.len();
    let t = Instant::now();
    let support = support_points.as_ref().map(|(points, sigma)| Support {
        points,
        scale: *sigma as f32,
    });
    let clean_stats = clean(&mut mesh, &opts.clean, support.as_ref());
    timings.clean_s = t.elapsed().as_secs_f64();
    let simplify_stats = (opts.max_faces > 0 || opts.simplify_error > 0.0)
        .then(|| simplify(&mut mesh, opts.max_faces, opts.simplify_error));

    let t = Instant::now();
    std::fs::create_dir_all(out).map_err(io(out))?;
    gltf::write_glb(&out.join("mesh.glb"), &mesh, capture.up_direction())
        .map_err(io(&out.join("mesh.glb")))?;
    mesh.write_ply(&out.join("mesh.ply"))
        .map_err(io(&out.join("mesh.ply")))?;
    timings.write_s = t.elapsed().as_secs_f64();
    timings.total_s = t0.elapsed().as_secs_f64();
    let metrics = MeshMetrics {
        method: opts.method,
        points_in,
        vertices_after_merge: merged,
        tetrahedra,
        faces_raw,
        faces: mesh.triangles.len(),
        vertices: mesh.positions.len(),
        timings,
        peak_memory_bytes: peak_memory_bytes(),
        graphcut: gc_stats,
        tsdf: tsdf_stats,
        clean: clean_stats,
        simplify: simplify_stats,
        options: opts.clone(),
    };
    let path = out.join("metrics.json");
    std::fs::write(&path, serde_json::to_string_pretty(&metrics).expect("json"))
        .map_err(io(&path))?;
    info!(
        faces = metrics.faces,
        seconds = metrics.timings.total_s,
        "mesh done"
    );
    Ok((mesh, metrics))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use comvs_core::testing;

    /// 3000 points on a sphere of radius 0.4 above the sample's ground, each seen by the
    /// cameras on its side (as in tests/cli_mesh.rs).
    pub(crate) fn sphere_cloud(centres: &[[f64; 3]]) -> PointCloud {
        let mut rng = testing::Rng::new(5);
        let mut c = PointCloud::default();
        let centre = [0.0, 0.0, 0.45];
        while c.len() < 3000 {
            let v = [0, 1, 2].map(|_| rng.f64() * 2.0 - 1.0);
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if !(0.05..=1.0).contains(&l) {
                continue;
            }
            let n = v.map(|x| x / l);
            let p = [0, 1, 2].map(|k| centre[k] + 0.4 * n[k]);
            let vis: Vec<u32> = (0..centres.len() as u32)
                .filter(|&k| {
                    let cc = centres[k as usize];
                    let d = [cc[0] - p[0], cc[1] - p[1], cc[2] - p[2]];
                    d[0] * n[0] + d[1] * n[1] + d[2] * n[2]
                        > 0.2 * (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                })
                .collect();
            if vis.is_empty() {
                continue;
            }
            c.positions.push(p.map(|x| x as f32));
            c.normals.push(n.map(|x| x as f32));
            c.colors.push([120, 80, 40]);
            c.confidence.push(1.0);
            c.visibility.push(vis);
        }
        c
    }

    #[test]
    fn a_face_budget_simplifies_the_cleaned_mesh_and_is_recorded() {
        let dir = tempfile::tempdir().unwrap();
        let capture = Capture::open(testing::sample()).unwrap();
        let centres: Vec<[f64; 3]> = capture.images.iter().map(|i| i.pose.centre()).collect();
        let points = dir.path().join("fused.ply");
        sphere_cloud(&centres).write_fused(&points).unwrap();

        let apply = |pairs: &[String]| {
            comvs_core::options::overrides::apply_strings(&MeshOptions::default(), pairs).unwrap()
        };
        let out = dir.path().join("full");
        let whole = apply(&["simplify_error=0".into()]);
        let (full, m) = run(&capture, &points, None, &whole, &out).unwrap();
        assert!(m.simplify.is_none());
        let json = std::fs::read_to_string(out.join("metrics.json")).unwrap();
        assert!(!json.contains("\"simplify\""), "{json}");
        // A run resumed after meshing reads these metrics back (pipeline::Pipeline::run).
        let back: MeshMetrics = serde_json::from_str(&json).unwrap();
        assert_eq!((back.faces, back.tetrahedra), (m.faces, m.tetrahedra));
        assert_eq!(back.clean.holes_filled, m.clean.holes_filled);
        let budget = full.triangles.len() / 3;
        assert!(budget > 100, "{} faces", full.triangles.len());

        let opts = apply(&["simplify_error=0".into(), format!("max_faces={budget}")]);
        let out = dir.path().join("budget");
        let (mesh, m) = run(&capture, &points, None, &opts, &out).unwrap();
        let s = m.simplify.as_ref().expect("simplify stats");
        assert_eq!(s.faces_before, full.triangles.len());
        assert!(mesh.triangles.len() <= budget && mesh.triangles.len() > budget * 3 / 4);
        assert_eq!((m.faces, s.faces_after), (mesh.triangles.len(), m.faces));
        assert!(super::super::clean::manifold_problems(&mesh).is_empty());
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("metrics.json")).unwrap())
                .unwrap();
        assert_eq!(json["simplify"]["faces_after"], mesh.triangles.len());
        assert_eq!(json["options"]["max_faces"], budget);
        // What was written is the simplified mesh, and both readers give it back.
        let ply = Mesh::read_ply(&out.join("mesh.ply")).unwrap();
        assert_eq!(ply.triangles, mesh.triangles);
        assert_eq!(ply.positions, mesh.positions);
        let glb = gltf::read_glb(&out.join("mesh.glb")).unwrap();
        assert_eq!(glb.triangles, mesh.triangles);
        assert_eq!(glb.colors.len(), mesh.colors.len());

        // The default: the error bound alone, recorded; a manifold that is no larger.
        let out = dir.path().join("default");
        let (mesh, m) = run(&capture, &points, None, &MeshOptions::default(), &out).unwrap();
        let s = m.simplify.as_ref().expect("the default simplifies");
        assert_eq!(s.max_error, comvs_core::options::mesh::SIMPLIFY_ERROR);
        assert_eq!((s.max_faces, s.faces_before), (0, full.triangles.len()));
        assert!(
            s.faces_after <= s.faces_before && s.faces_after > 0,
            "{s:?}"
        );
        assert!(s.error <= s.max_error, "{s:?}");
        assert_eq!(m.faces, mesh.triangles.len());
        assert!(super::super::clean::manifold_problems(&mesh).is_empty());
    }
}
