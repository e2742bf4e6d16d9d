//! The refinement driver (ARCHITECTURE.md, "Mesh refinement"): loads the views as grey
//! pyramids, pairs each with its best source views, runs the coarse-to-fine gradient
//! descent and writes `mesh.glb`, `mesh.ply` and `metrics.json`.
//!
//! One iteration at scale s renders the mesh in every view, sums the photometric gradient
//! of every (reference, source) pair ([`super::photo`]) per vertex, and moves each vertex
//! by −τ·σ_v·clamp(ĝ_v σ_v / G, 1): ĝ_v is the vertex's gradient averaged over the pixels
//! that see it, σ_v its pixel footprint (world length of one pixel at scale s), G the 90th
//! percentile of |ĝ σ| over the vertices, and τ the trust radius in pixels (from `step_px`
//! decaying geometrically to `step_px · final_step_fraction` over the scale's iterations).
//! Then the thin-plate step ([`super::regularity`]) with weight `regularity`. Visibility is
//! recomputed every iteration.

use std::path::{Path, PathBuf};
use std::time::Instant;

use comvs_core::data::Mesh;
use comvs_core::geometry::Vec3;
use comvs_core::options::RefineOptions;
use comvs_core::scene::{Capture, LoadError, ViewGeometry};

use super::Surface;
use super::gpu::RefineKernels;
pub use super::metrics::{RefineMetrics, RefineTimings, ScaleMetrics};
use super::photo::{
    Level, Lookup, PairTerm, PhotoParams, VertexGradient, pair_term, pair_term_from,
};
use super::raster::{Raster, rasterize, to_camera};
use super::regularity::{boundary_vertices, neighbours, thin_plate_step};
use super::remesh::remesh;
pub use super::views::{RefineView, at_scale, load_views, view_pairs};
use crate::gpu::{Gpu, GpuError};

#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    #[error("{}: {message}", path.display())]
    MeshFile { path: PathBuf, message: String },
    #[error("the mesh has no faces")]
    EmptyMesh,
    #[error(
        "the mesh is outside every view: none of the {views} views sees a face of it (is it \
         the mesh of this capture, in the same coordinates?)"
    )]
    NotSeen { views: usize },
    #[error("the capture has no pair of views to compare (it needs at least two images)")]
    NoPairs,
    #[error(transparent)]
    Load(#[from] LoadError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

impl RefineError {
    /// The user's input is at fault (not retried, exit status 2).
    pub fn is_bad_input(&self) -> bool {
        !matches!(self, RefineError::Io { .. } | RefineError::Gpu(_))
    }
}

/// What one evaluation of the energy gives.
struct Evaluation {
    term: PairTerm,
    grad: Option<VertexGradient>,
}

/// Runs `f(i)` for `0..n` on the machine's cores, in order.
fn par_map<T: Send>(n: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let threads = std::thread::available_parallelism()
        .map(|t| t.get())
        .unwrap_or(1)
        .min(n.max(1));
    if threads <= 1 {
        return (0..n).map(f).collect();
    }
    let chunk = n.div_ceil(threads);
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let f = &f;
                s.spawn(move || {
                    (t * chunk..((t + 1) * chunk).min(n))
                        .map(f)
                        .collect::<Vec<T>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("refinement thread"))
            .collect()
    })
}

/// The mesh rendered in every view, on `gpu` when given, else on the CPU's cores.
fn render_all(s: &Surface, cams: &[ViewGeometry], gpu: OnGpu) -> Result<Vec<Raster>, GpuError> {
    match gpu {
        Some((g, k)) => cams
            .iter()
            .map(|c| {
                k.raster
                    .rasterize(g, c, &to_camera(c, &s.positions), &s.triangles)
            })
            .collect(),
        None => Ok(par_map(cams.len(), |i| {
            rasterize(&cams[i], &to_camera(&cams[i], &s.positions), &s.triangles)
        })),
    }
}

/// The GPU the rendering and the per-pixel lookups run on, with its kernels.
type OnGpu<'a> = Option<(&'a Gpu, &'a RefineKernels)>;

/// The energy of every pair at one scale, with the summed gradient when `with_grad`. The
/// lookups run on `gpu` when given, the rest on the CPU's cores.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    s: &Surface,
    cams: &[ViewGeometry],
    images: &[&[f32]],
    rasters: &[Raster],
    pairs: &[(usize, usize)],
    params: &PhotoParams,
    with_grad: bool,
    gpu: OnGpu,
) -> Result<Evaluation, GpuError> {
    let level = |i: usize| Level {
        view: &cams[i],
        grey: images[i],
        raster: &rasters[i],
    };
    let lookups: Option<Vec<Lookup>> = match gpu {
        Some((g, k)) => Some(
            pairs
                .iter()
                .map(|&(i, j)| {
                    k.lookup
                        .lookup(g, &s.positions, &s.triangles, level(i), level(j), params)
                })
                .collect::<Result<_, _>>()?,
        ),
        None => None,
    };
    let parts = par_map(pairs.len(), |p| {
        let (i, j) = pairs[p];
        let mut g = with_grad.then(|| VertexGradient::new(s.positions.len()));
        let t = match &lookups {
            Some(l) => pair_term_from(
                &l[p],
                &s.positions,
                &s.triangles,
                level(i),
                params,
                g.as_mut(),
            ),
            None => pair_term(
                &s.positions,
                &s.triangles,
                level(i),
                level(j),
                params,
                g.as_mut(),
            ),
        };
        (t, g)
    });
    let mut term = PairTerm::default();
    let mut grad = with_grad.then(|| VertexGradient::new(s.positions.len()));
    for (t, g) in parts {
        term.energy += t.energy;
        term.windows += t.windows;
        if let (Some(total), Some(g)) = (grad.as_mut(), g) {
            for v in 0..total.grad.len() {
                for c in 0..3 {
                    total.grad[v][c] += g.grad[v][c];
                }
                total.weight[v] += g.weight[v];
                total.footprint[v] += g.footprint[v];
            }
        }
    }
    Ok(Evaluation { term, grad })
}

fn mean_energy(t: &PairTerm) -> f64 {
    if t.windows == 0 {
        0.0
    } else {
        t.energy / t.windows as f64
    }
}

/// The pixel footprint at `x`: the smallest camera depth / focal length over the views that
/// have `x` in front of them and inside their image.
fn footprint_at(cams: &[ViewGeometry], x: Vec3) -> f64 {
    let mut best = f64::INFINITY;
    for c in cams {
        if let Some((px, z)) = c.project(x)
            && c.contains(px)
        {
            best = best.min(z / c.intrinsics.fx);
        }
    }
    best
}

/// Refines `surface` in place, the per-pixel lookups on `gpu` when given (else on the CPU's
/// cores). `progress(fraction, message)` is called once per step.
pub fn refine(
    surface: &mut Surface,
    views: &[RefineView],
    pairs: &[(usize, usize)],
    opts: &RefineOptions,
    gpu: Option<&Gpu>,
    progress: &mut dyn FnMut(f64, String),
) -> Result<(f64, f64, Vec<ScaleMetrics>), RefineError> {
    if surface.triangles.is_empty() {
        return Err(RefineError::EmptyMesh);
    }
    if pairs.is_empty() {
        return Err(RefineError::NoPairs);
    }
    let params = PhotoParams {
        window_radius: opts.window_radius,
        min_variance: opts.min_variance as f64,
        occlusion_tolerance: opts.occlusion_tolerance,
    };
    let kernels = gpu.map(RefineKernels::new).transpose()?;
    let on_gpu: OnGpu = gpu.zip(kernels.as_ref());
    let scales = opts
        .scales
        .min(views.iter().map(|v| v.levels.len()).min().unwrap_or(1));
    let cams_at = |s: usize| -> Vec<ViewGeometry> {
        views.iter().map(|v| at_scale(&v.geometry, s)).collect()
    };
    let images_at = |s: usize| -> Vec<&[f32]> { views.iter().map(|v| &v.levels[s][..]).collect() };

    // The starting energy at the finest scale; a mesh no view sees is an error.
    let fine = cams_at(0);
    let fine_images = images_at(0);
    let rasters = render_all(surface, &fine, on_gpu)?;
    if rasters.iter().all(|r| r.covered() == 0) {
        return Err(RefineError::NotSeen { views: views.len() });
    }
    let before = evaluate(
        surface,
        &fine,
        &fine_images,
        &rasters,
        pairs,
        &params,
        false,
        on_gpu,
    )?;
    let energy_before = mean_energy(&before.term);

    // Edge lengths counted at `edge_size`: in pixels of the finest images, times this.
    let finest = views
        .iter()
        .map(|v| v.geometry.width.max(v.geometry.height))
        .max()
        .unwrap_or(1) as f64;
    let edge_ratio = match opts.edge_size {
        0 => 1.0,
        at => finest / (at as f64).min(finest),
    };
    let total_steps = (scales * opts.iterations).max(1);
    let mut done = 0;
    let mut per_scale = Vec::new();
    for s in (0..scales).rev() {
        let t = Instant::now();
        let cams = cams_at(s);
        let images = images_at(s);
        let stats = remesh(
            surface,
            |x| footprint_at(&cams, x),
            opts.max_edge_px * edge_ratio,
            opts.min_edge_px * edge_ratio,
        );
        let nb = neighbours(surface.positions.len(), &surface.triangles);
        let border = boundary_vertices(surface.positions.len(), &surface.triangles);
        let mut m = ScaleMetrics {
            scale: s,
            width: cams[0].width,
            height: cams[0].height,
            remesh: stats,
            vertices: surface.positions.len(),
            faces: surface.triangles.len(),
            energy: Vec::new(),
            windows: Vec::new(),
            step_px: Vec::new(),
            seconds: 0.0,
        };
        for it in 0..opts.iterations {
            let rasters = render_all(surface, &cams, on_gpu)?;
            let e = evaluate(
                surface, &cams, &images, &rasters, pairs, &params, true, on_gpu,
            )?;
            let tau = opts.step_px
                * opts
                    .final_step_fraction
                    .powf(it as f64 / (opts.iterations.max(2) - 1) as f64);
            m.energy.push(mean_energy(&e.term));
            m.windows.push(e.term.windows);
            m.step_px.push(tau);
            step(surface, &e.grad.expect("asked for"), tau);
            if opts.regularity > 0.0 {
                let d = thin_plate_step(&surface.positions, &nb, &border, opts.regularity);
                for (p, d) in surface.positions.iter_mut().zip(&d) {
                    for c in 0..3 {
                        p[c] += d[c];
                    }
                }
            }
            done += 1;
            progress(
                done as f64 / total_steps as f64,
                format!(
                    "scale {s}: step {}/{} (1 − ZNCC {:.4})",
                    it + 1,
                    opts.iterations,
                    m.energy.last().unwrap()
                ),
            );
        }
        m.seconds = t.elapsed().as_secs_f64();
        tracing::info!(
            scale = s,
            faces = m.faces,
            energy_first = m.energy.first().copied().unwrap_or(0.0),
            energy_last = m.energy.last().copied().unwrap_or(0.0),
            seconds = m.seconds,
            "refinement scale done"
        );
        per_scale.push(m);
    }
    let rasters = render_all(surface, &fine, on_gpu)?;
    let after = evaluate(
        surface,
        &fine,
        &fine_images,
        &rasters,
        pairs,
        &params,
        false,
        on_gpu,
    )?;
    Ok((energy_before, mean_energy(&after.term), per_scale))
}

/// One photometric step with trust radius `tau` pixels.
fn step(surface: &mut Surface, g: &VertexGradient, tau: f64) {
    // ĝσ per vertex: the energy change for a move of one pixel footprint.
    let scaled: Vec<Option<(Vec3, f64)>> = (0..surface.positions.len())
        .map(|v| {
            let w = g.weight[v];
            if w < 0.5 {
                return None;
            }
            let sigma = g.footprint[v] / w;
            Some((g.grad[v].map(|c| c / w * sigma), sigma))
        })
        .collect();
    let mut mags: Vec<f64> = scaled
        .iter()
        .flatten()
        .map(|(d, _)| (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt())
        .filter(|m| *m > 0.0)
        .collect();
    if mags.is_empty() {
        return;
    }
    let k = (mags.len() * 9 / 10).min(mags.len() - 1);
    let g90 = *mags.select_nth_unstable_by(k, f64::total_cmp).1;
    for (p, s) in surface.positions.iter_mut().zip(&scaled) {
        let Some((d, sigma)) = s else { continue };
        let m = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / g90;
        let clamp = if m > 1.0 { 1.0 / m } else { 1.0 };
        for c in 0..3 {
            p[c] -= tau * sigma * d[c] / g90 * clamp;
        }
    }
}

/// Gives each vertex the mean colour of the views that see it (its depth within
/// `tolerance` of the mesh rendered there): the vertices moved, so the input's colours no
/// longer sit where the images put them. A vertex no view sees keeps its colour.
pub fn recolour(surface: &mut Surface, views: &[RefineView], tolerance: f64) {
    let cams: Vec<ViewGeometry> = views.iter().map(|v| v.geometry).collect();
    let rasters = render_all(surface, &cams, None).expect("the CPU rendering cannot fail");
    let colours = par_map(surface.positions.len(), |v| {
        let p = surface.positions[v];
        let mut sum = [0u64; 3];
        let mut n = 0u64;
        for ((view, cam), raster) in views.iter().zip(&cams).zip(&rasters) {
            if view.rgb.is_empty() {
                continue;
            }
            let Some((px, z)) = cam.project(p) else {
                continue;
            };
            if !cam.contains(px) {
                continue;
            }
            let i = px[1] as usize * cam.width as usize + px[0] as usize;
            let seen = raster.depth[i] as f64;
            if seen <= 0.0 || (z - seen).abs() > tolerance * seen {
                continue;
            }
            for c in 0..3 {
                sum[c] += view.rgb[3 * i + c] as u64;
            }
            n += 1;
        }
        (n > 0).then(|| sum.map(|s| ((s + n / 2) / n) as u8))
    });
    for (c, new) in surface.colors.iter_mut().zip(colours) {
        if let Some(new) = new {
            *c = new;
        }
    }
}

/// Reads a mesh in the capture's coordinates from PLY or glb (by extension; a glb's scene
/// is Y-up, as [`crate::export::gltf::to_glb`] writes it for a capture whose up is `up`).
pub fn read_mesh(path: &Path, up: Option<Vec3>) -> Result<Mesh, RefineError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let bad = |message: String| RefineError::MeshFile {
        path: path.to_path_buf(),
        message,
    };
    if !path.is_file() {
        return Err(bad("no such file".into()));
    }
    let mesh = match ext.as_deref() {
        Some("ply") => Mesh::read_ply(path).map_err(|e| bad(e.to_string()))?,
        Some("glb") => {
            let mut m = crate::export::gltf::read_glb(path).map_err(|e| bad(e.to_string()))?;
            crate::export::gltf::scene_to_capture(&mut m, up);
            m
        }
        _ => return Err(bad("expected a .ply or .glb mesh".into())),
    };
    if mesh.triangles.is_empty() {
        return Err(bad("the mesh has no faces".into()));
    }
    Ok(mesh)
}

/// The GPU the refinement's lookups should use: a real one; on lavapipe the CPU's own
/// threads are faster.
pub fn lookup_gpu(gpu: Option<&Gpu>) -> Option<&Gpu> {
    gpu.filter(|g| !g.is_cpu())
}

/// `comvs refine-mesh`: refines the mesh at `mesh_path` with the capture's views (the
/// lookups on `gpu` when given) and writes `out/mesh.glb`, `out/mesh.ply`,
/// `out/metrics.json`.
pub fn refine_files(
    capture: &Capture,
    mesh_path: &Path,
    out: &Path,
    opts: &RefineOptions,
    gpu: Option<&Gpu>,
    progress: &mut dyn FnMut(f64, String),
) -> Result<(Mesh, RefineMetrics), RefineError> {
    let t0 = Instant::now();
    let mesh = read_mesh(mesh_path, capture.up_direction())?;
    let mut surface = Surface::from_mesh(&mesh);
    let (vertices_before, faces_before) = (surface.positions.len(), surface.triangles.len());
    progress(0.0, "loading views".into());
    let views = load_views(capture, opts.max_size, opts.scales)?;
    let geoms: Vec<ViewGeometry> = views.iter().map(|v| v.geometry).collect();
    let pairs = view_pairs(capture, &geoms, opts.views_per_pair);
    let load_s = t0.elapsed().as_secs_f64();
    let t = Instant::now();
    let (energy_before, energy_after, scales) =
        refine(&mut surface, &views, &pairs, opts, gpu, progress)?;
    recolour(&mut surface, &views, opts.occlusion_tolerance);
    let refine_s = t.elapsed().as_secs_f64();
    let mut refined = surface.to_mesh();
    let simplify = (opts.max_faces > 0 || opts.simplify_error > 0.0).then(|| {
        crate::mesh::simplify::simplify(&mut refined, opts.max_faces, opts.simplify_error)
    });
    let t = Instant::now();
    std::fs::create_dir_all(out).map_err(|source| RefineError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let io = |path: PathBuf| move |source| RefineError::Io { path, source };
    crate::export::gltf::write_glb(&out.join("mesh.glb"), &refined, capture.up_direction())
        .map_err(io(out.join("mesh.glb")))?;
    refined
        .write_ply(&out.join("mesh.ply"))
        .map_err(io(out.join("mesh.ply")))?;
    let write_s = t.elapsed().as_secs_f64();
    let metrics = RefineMetrics {
        vertices_before,
        faces_before,
        vertices_after: refined.positions.len(),
        faces_after: refined.triangles.len(),
        views: views.len(),
        pairs: pairs.len(),
        energy_before,
        energy_after,
        scales,
        simplify,
        manifold_problems: crate::mesh::clean::manifold_problems(&refined).len(),
        device: gpu.map(|g| g.describe()).unwrap_or_else(|| "cpu".into()),
        options: opts.clone(),
        timings: RefineTimings {
            load_s,
            refine_s,
            write_s,
            total_s: t0.elapsed().as_secs_f64(),
            peak_memory_bytes: crate::mesh::run::peak_memory_bytes(),
        },
    };
    let path = out.join("metrics.json");
    std::fs::write(&path, serde_json::to_string_pretty(&metrics).expect("json"))
        .map_err(io(path.clone()))?;
    Ok((refined, metrics))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mvs::pyramid::{cpu, half_size};
    use comvs_core::geometry::{Pose, cross, normalize, scale, sub};
    use comvs_core::scene::Intrinsics;

    /// A camera at `centre` looking at the origin, z up, `size²` pixels.
    fn look_at(centre: Vec3, size: u32) -> ViewGeometry {
        let z = normalize(scale(centre, -1.0));
        let x = normalize(cross(z, [0.0, 0.0, 1.0]));
        let y = cross(z, x);
        let rotation = [x, y, z];
        let t = comvs_core::geometry::mat_vec(&rotation, centre);
        ViewGeometry {
            width: size,
            height: size,
            intrinsics: Intrinsics {
                fx: size as f64 * 1.2,
                fy: size as f64 * 1.2,
                cx: size as f64 / 2.0,
                cy: size as f64 / 2.0,
            },
            pose: Pose {
                rotation,
                translation: scale(t, -1.0),
            },
        }
    }

    fn texture(p: Vec3) -> f64 {
        0.5 + 0.2 * (9.0 * p[0]).sin() * (7.0 * p[1] + 2.0 * p[2]).cos()
            + 0.15 * (13.0 * p[2] - 4.0 * p[0]).sin()
    }

    /// The unit sphere, textured, as `view` sees it (background: a different pattern).
    fn render_sphere(view: &ViewGeometry) -> Vec<f32> {
        let c = view.centre();
        let mut out = Vec::new();
        for y in 0..view.height {
            for x in 0..view.width {
                let r = super::super::raster::world_ray(view, [x as f64 + 0.5, y as f64 + 0.5]);
                let d = normalize(r);
                let b = comvs_core::geometry::dot(c, d);
                let disc = b * b - (comvs_core::geometry::dot(c, c) - 1.0);
                let v = if disc >= 0.0 {
                    let t = -b - disc.sqrt();
                    texture([c[0] + t * d[0], c[1] + t * d[1], c[2] + t * d[2]])
                } else {
                    0.3 + 0.1 * ((x * 7 + y * 3) % 5) as f64 / 5.0
                };
                out.push(v as f32);
            }
        }
        out
    }

    fn noisy_sphere(seed: u64, noise: f64) -> Surface {
        let mut s = super::super::octahedron(128);
        while s.triangles.len() < 1500 {
            super::super::remesh::remesh(&mut s, |_| 1e-9, 1.0, 0.0);
            for p in &mut s.positions {
                *p = normalize(*p);
            }
        }
        let mut rng = comvs_core::random::Rng::new(seed);
        for p in &mut s.positions {
            let k = 1.0 + noise * (2.0 * rng.f64() - 1.0);
            *p = scale(*p, k);
        }
        s
    }

    fn mean_error(s: &Surface) -> f64 {
        s.positions
            .iter()
            .map(|p| (comvs_core::geometry::norm(*p) - 1.0).abs())
            .sum::<f64>()
            / s.positions.len() as f64
    }

    fn scene(size: u32, scales: usize) -> (Vec<RefineView>, Vec<(usize, usize)>) {
        let n = 10;
        let mut views = Vec::new();
        for i in 0..n {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            let e: f64 = if i % 2 == 0 { 0.35 } else { -0.2 };
            let c = [
                3.0 * a.cos() * e.cos(),
                3.0 * a.sin() * e.cos(),
                3.0 * e.sin(),
            ];
            let g = look_at(c, size);
            let grey = render_sphere(&g);
            let mut levels = vec![grey];
            let mut sz = (size, size);
            for _ in 1..scales {
                let next = cpu::downsample(levels.last().unwrap(), sz);
                sz = half_size(sz.0, sz.1);
                levels.push(next);
            }
            views.push(RefineView {
                geometry: g,
                levels,
                rgb: Vec::new(),
            });
        }
        let pairs = (0..n)
            .flat_map(|i| [(i, (i + 1) % n), (i, (i + n - 1) % n)])
            .collect();
        (views, pairs)
    }

    #[test]
    fn a_noisy_sphere_converges_toward_the_true_surface() {
        let (views, pairs) = scene(128, 2);
        let start = noisy_sphere(5, 0.04);
        let e0 = mean_error(&start);
        let mut full = f64::NAN;
        for (regularity, factor) in [(0.0, 2.0), (RefineOptions::default().regularity, 3.0)] {
            let mut s = start.clone();
            let opts = RefineOptions {
                regularity,
                ..Default::default()
            };
            let t = std::time::Instant::now();
            let (before, after, scales) =
                refine(&mut s, &views, &pairs, &opts, None, &mut |_, _| {}).unwrap();
            let seconds = t.elapsed().as_secs_f64();
            let e1 = mean_error(&s);
            eprintln!(
                "regularity {regularity}: mean |r − 1| {e0:.4} → {e1:.4}, 1 − ZNCC {before:.4} → \
                 {after:.4}, faces {} → {}, {seconds:.2} s on the CPU",
                start.triangles.len(),
                s.triangles.len()
            );
            assert!(e1 * factor < e0, "regularity {regularity}: {e0} → {e1}");
            full = e1;
            assert!(after < before);
            assert_eq!(scales.len(), 2);
            let problems = crate::mesh::clean::manifold_problems(&s.to_mesh());
            assert!(problems.is_empty(), "{problems:?}");
            assert!(crate::mesh::clean::is_watertight(&s.to_mesh()));
        }
        // The same with the lookups on the GPU (lavapipe here): the same convergence.
        let mut s = start.clone();
        let gpu = crate::gpu::Gpu::shared().expect("a GPU or lavapipe");
        let t = std::time::Instant::now();
        refine(
            &mut s,
            &views,
            &pairs,
            &RefineOptions::default(),
            Some(gpu),
            &mut |_, _| {},
        )
        .unwrap();
        let on_gpu = mean_error(&s);
        eprintln!(
            "rendering and lookups on {}: mean |r − 1| {e0:.4} → {on_gpu:.4} in {:.2} s",
            gpu.describe(),
            t.elapsed().as_secs_f64()
        );
        assert!((on_gpu - full).abs() < 0.2 * full, "{on_gpu} vs {full}");
        // Regularity alone (no photometric evidence: flat images) does not get there: the
        // images do the work.
        let mut flat = views.clone();
        for v in &mut flat {
            for l in &mut v.levels {
                l.iter_mut().for_each(|p| *p = 0.5);
            }
        }
        let mut s = start.clone();
        let _ = refine(
            &mut s,
            &flat,
            &pairs,
            &RefineOptions::default(),
            None,
            &mut |_, _| {},
        );
        let regularity_only = mean_error(&s);
        eprintln!("flat images: mean |r − 1| {e0:.4} → {regularity_only:.4}");
        assert!(full * 1.5 < regularity_only, "{full} vs {regularity_only}");
    }

    #[test]
    fn bad_meshes_are_clear_errors() {
        let (views, pairs) = scene(32, 1);
        let opts = RefineOptions::default();
        let mut empty = Surface::default();
        let e = refine(&mut empty, &views, &pairs, &opts, None, &mut |_, _| {}).unwrap_err();
        assert!(matches!(e, RefineError::EmptyMesh), "{e}");
        // The sphere moved far behind every camera's view.
        let mut away = noisy_sphere(1, 0.0);
        for p in &mut away.positions {
            *p = sub(*p, [0.0, 0.0, 100.0]);
        }
        let e = refine(&mut away, &views, &pairs, &opts, None, &mut |_, _| {}).unwrap_err();
        assert!(matches!(e, RefineError::NotSeen { views: 10 }), "{e}");
        assert!(e.to_string().contains("outside every view"));
        let e = refine(
            &mut noisy_sphere(1, 0.0),
            &views,
            &[],
            &opts,
            None,
            &mut |_, _| {},
        )
        .unwrap_err();
        assert!(matches!(e, RefineError::NoPairs));
    }
}
