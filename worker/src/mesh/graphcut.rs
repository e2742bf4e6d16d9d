//! Visibility graph-cut surface extraction (ARCHITECTURE.md, "Meshing"; Labatut et al. 2009 style).
//!
//! 1. Delaunay tetrahedralization of the samples and the camera centres.
//! 2. For every (sample, view) ray: the camera's first cell gets source (outside) weight α;
//!    each facet crossed on the way to the sample gets α·(1 − exp(−d²/2σ²)) on the arc from the
//!    camera side to the far side (d = distance from the crossing to the sample), so cutting free
//!    space is expensive except right at the sample; the cells σ/4 and σ behind the sample get
//!    sink (inside) weight α/2 each. σ is a multiple of the median Delaunay edge length.
//! 3. A surface-quality term λ·(1 − min(cos φ, cos ψ)) on every facet, φ and ψ the angles
//!    between the facet and the circumspheres on its two sides (cheap between two large empty
//!    balls, i.e. on a well-sampled surface).
//! 4. Boykov–Kolmogorov min cut; the surface is the facets between inside and outside cells,
//!    oriented outward.

use comvs_core::options::GraphCutOptions;
use serde::Serialize;

use super::Mesh;
// Exact orientation signs, filtered: the walks test millions of them.
use super::delaunay::predicates::orient3d_filtered as orient;
use super::delaunay::{Delaunay, DelaunayError, FACE, INFINITE};
use super::maxflow::{MaxFlow, Segment};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraphCutError {
    #[error(transparent)]
    Delaunay(#[from] DelaunayError),
    #[error("point {point} names view {view}, but there are {views} cameras")]
    UnknownView {
        point: usize,
        view: u32,
        views: usize,
    },
    #[error("{points} points but {visibility} visibility lists")]
    VisibilityCount { points: usize, visibility: usize },
    #[error("no point has visibility: the graph cut needs to know which cameras saw each point")]
    NoVisibility,
}

#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct GraphCutStats {
    pub points_in: usize,
    pub vertices: usize,
    pub tetrahedra: usize,
    pub rays: usize,
    pub rays_abandoned: usize,
    pub sigma: f64,
    pub inside_cells: usize,
    pub faces: usize,
    pub delaunay_s: f64,
    pub rays_s: f64,
    pub maxflow_s: f64,
    pub extract_s: f64,
}

/// Rays walked per batch (the walk results of a batch are held until their weights are added).
const RAY_BATCH: usize = 1 << 15;
/// Threads for the ray walks at most (each holds a mark per tetrahedron).
const MAX_RAY_THREADS: usize = 16;

/// Where behind a sample, in units of σ, its ray's inside weight goes (split evenly). The
/// deep cell keeps a closed surface's interior inside; the shallow one holds the surface at
/// the samples where nothing but the samples bounds it (a noisy ground sheet, whose cells σ
/// behind lie under its lowest samples: there the cut followed big flat facets through
/// those, several millimetres under the ground, which the cleaning then dropped as holes).
const SINK_DEPTHS: [f64; 2] = [0.25, 1.0];

/// Source weight (× α) of the cells around each camera centre: large enough to never be cut.
const CAMERA_CELL_WEIGHT: f32 = 1.0e4;

pub fn graph_cut(
    points: &[[f32; 3]],
    colors: &[[u8; 3]],
    visibility: &[Vec<u32>],
    cameras: &[[f64; 3]],
    opts: &GraphCutOptions,
) -> Result<(Mesh, GraphCutStats), GraphCutError> {
    if visibility.len() != points.len() {
        return Err(GraphCutError::VisibilityCount {
            points: points.len(),
            visibility: visibility.len(),
        });
    }
    for (i, vis) in visibility.iter().enumerate() {
        if let Some(&v) = vis.iter().find(|&&v| v as usize >= cameras.len()) {
            return Err(GraphCutError::UnknownView {
                point: i,
                view: v,
                views: cameras.len(),
            });
        }
    }
    if visibility.iter().all(Vec::is_empty) {
        return Err(GraphCutError::NoVisibility);
    }
    let mut stats = GraphCutStats {
        points_in: points.len(),
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let mut input: Vec<[f64; 3]> = points.iter().map(|p| p.map(|c| c as f64)).collect();
    input.extend_from_slice(cameras);
    let dt = Delaunay::build(&input)?;
    stats.delaunay_s = t0.elapsed().as_secs_f64();
    stats.vertices = dt.vertex_count();
    stats.tetrahedra = dt.finite_count();

    let t = std::time::Instant::now();
    let n_tets = dt.tet_slots();
    let sigma = opts.sigma_factor * median_edge_length(&dt);
    stats.sigma = sigma;
    let camera_vertex: Vec<u32> = (0..cameras.len())
        .map(|k| dt.vertex_of_input[points.len() + k])
        .collect();
    let incident = incident_tets(&dt);

    // Terminal and facet weights accumulate here, then go into the flow graph.
    let mut source_w = vec![0.0f32; n_tets];
    let mut sink_w = vec![0.0f32; n_tets];
    let mut facet_w = vec![[0.0f32; 4]; n_tets];
    let is_camera: Vec<bool> = {
        let mut v = vec![false; dt.vertex_count()];
        for &c in &camera_vertex {
            v[c as usize] = true;
        }
        v
    };
    // (camera vertex, sample vertex) per ray, in input order.
    let mut rays: Vec<(u32, u32)> = Vec::new();
    for (i, vis) in visibility.iter().enumerate() {
        let p = dt.vertex_of_input[i];
        if is_camera[p as usize] {
            continue;
        }
        for &view in vis {
            let c = camera_vertex[view as usize];
            if c != p {
                rays.push((c, p));
            }
        }
    }
    stats.rays = rays.len();
    // Threads walk a batch of rays each (one walker apiece), then the weights are added in
    // ray order, so the sums and the cut are the same whatever the number of threads.
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .clamp(1, MAX_RAY_THREADS);
    let mut walkers: Vec<Walker> = (0..threads).map(|_| Walker::new(&dt, &incident)).collect();
    for batch in rays.chunks(RAY_BATCH) {
        let per_thread = batch.len().div_ceil(threads);
        let walked: Vec<Vec<Option<Ray>>> = std::thread::scope(|s| {
            let handles: Vec<_> = walkers
                .iter_mut()
                .zip(batch.chunks(per_thread))
                .map(|(walker, chunk)| {
                    s.spawn(move || {
                        chunk
                            .iter()
                            .map(|&(c, p)| walker.walk(c, p, sigma, opts.max_walk))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().expect("ray walker panicked"))
                .collect()
        });
        for ray in walked.into_iter().flatten() {
            match ray {
                Some(ray) => {
                    source_w[ray.first as usize] += opts.alpha;
                    for (tet, face, d) in ray.crossings {
                        let w =
                            opts.alpha * (1.0 - (-(d * d) / (2.0 * sigma * sigma)).exp()) as f32;
                        facet_w[tet as usize][face] += w;
                    }
                    for &cell in &ray.behind {
                        sink_w[cell as usize] += opts.alpha / SINK_DEPTHS.len() as f32;
                    }
                }
                None => stats.rays_abandoned += 1,
            }
        }
    }
    let walker = &mut walkers[0];
    // Cells touching a camera are free space: the camera looks out of them.
    for &c in &camera_vertex {
        walker.star(c);
        for &t in &walker.around {
            source_w[t as usize] += CAMERA_CELL_WEIGHT * opts.alpha;
        }
    }
    stats.rays_s = t.elapsed().as_secs_f64();

    let t = std::time::Instant::now();
    let quality = facet_quality(&dt);
    let mut flow = MaxFlow::new(n_tets, n_tets * 2);
    for tet in dt.live() {
        let k = tet as usize;
        if source_w[k] > 0.0 || sink_w[k] > 0.0 {
            flow.add_terminal(tet, source_w[k], sink_w[k]);
        }
        for f in 0..4 {
            let n = dt.adjacent(k)[f];
            if n < tet {
                continue; // each facet once, from its lower-numbered side
            }
            let g = dt
                .adjacent(n as usize)
                .iter()
                .position(|&x| x == tet)
                .expect("neighbour link");
            let q = opts.lambda * quality[k][f];
            flow.add_edge(tet, n, facet_w[k][f] + q, facet_w[n as usize][g] + q);
        }
    }
    flow.solve();
    stats.maxflow_s = t.elapsed().as_secs_f64();

    let t = std::time::Instant::now();
    let inside: Vec<bool> = (0..n_tets as u32)
        .map(|tet| flow.segment(tet) == Segment::Sink)
        .collect();
    stats.inside_cells = dt.live().filter(|&t| inside[t as usize]).count();
    let mut mesh = Mesh::default();
    let mut remap = vec![u32::MAX; dt.vertex_count()];
    // Colours per Delaunay vertex: the first input point merged into it.
    let mut vertex_color = vec![[160u8; 3]; dt.vertex_count()];
    for (i, c) in colors.iter().enumerate() {
        vertex_color[dt.vertex_of_input[i] as usize] = *c;
    }
    for tet in dt.live() {
        if !inside[tet as usize] {
            continue;
        }
        let v = dt.tet(tet as usize);
        for f in 0..4 {
            let n = dt.adjacent(tet as usize)[f];
            if inside[n as usize] {
                continue;
            }
            let tri = FACE[f].map(|k| v[k]);
            if tri.contains(&INFINITE) || tri.iter().any(|&x| is_camera[x as usize]) {
                continue;
            }
            let idx = tri.map(|x| {
                if remap[x as usize] == u32::MAX {
                    remap[x as usize] = mesh.positions.len() as u32;
                    mesh.positions.push(dt.points[x as usize].map(|c| c as f32));
                    mesh.colors.push(vertex_color[x as usize]);
                }
                remap[x as usize]
            });
            mesh.triangles.push(idx);
        }
    }
    mesh.compute_normals();
    stats.faces = mesh.triangles.len();
    stats.extract_s = t.elapsed().as_secs_f64();
    Ok((mesh, stats))
}

/// One tetrahedron per vertex (any that contains it).
fn incident_tets(dt: &Delaunay) -> Vec<u32> {
    let mut inc = vec![u32::MAX; dt.vertex_count()];
    for t in dt.live() {
        for &v in &dt.tet(t as usize) {
            if v != INFINITE && inc[v as usize] == u32::MAX {
                inc[v as usize] = t;
            }
        }
    }
    inc
}

fn median_edge_length(dt: &Delaunay) -> f64 {
    let mut lengths: Vec<f64> = Vec::new();
    for (k, t) in dt.live().filter(|&t| !dt.is_infinite(t)).enumerate() {
        if k % 7 != 0 && k > 1000 {
            continue; // a sample is enough for a median
        }
        let v = dt.tet(t as usize);
        for (a, b) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
            let (p, q) = (dt.points[v[a] as usize], dt.points[v[b] as usize]);
            lengths.push(
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt(),
            );
        }
    }
    if lengths.is_empty() {
        return 1.0;
    }
    let mid = lengths.len() / 2;
    lengths.select_nth_unstable_by(mid, f64::total_cmp);
    lengths[mid]
}

/// 1 − cos of the angle between facet f of tet t and t's circumsphere, where cos = signed
/// distance of the circumcentre to the facet plane (positive on t's side) over the radius;
/// per facet and side, later combined as 1 − min(cos φ, cos ψ) = max of the two.
fn facet_quality(dt: &Delaunay) -> Vec<[f32; 4]> {
    let mut side_cos = vec![[1.0f32; 4]; dt.tet_slots()];
    for t in dt.live() {
        let v = dt.tet(t as usize);
        if v.contains(&INFINITE) {
            continue; // an infinite cell's sphere is a half-space: cos = 1
        }
        let p = v.map(|i| dt.points[i as usize]);
        let Some((centre, radius)) = circumsphere(&p) else {
            continue;
        };
        for f in 0..4 {
            let tri = FACE[f].map(|k| p[k]);
            let n = normal(&tri);
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if len == 0.0 {
                continue;
            }
            // The outward normal points away from the opposite vertex; t's side is −n.
            let d = -((centre[0] - tri[0][0]) * n[0]
                + (centre[1] - tri[0][1]) * n[1]
                + (centre[2] - tri[0][2]) * n[2])
                / len;
            side_cos[t as usize][f] = (d / radius).clamp(-1.0, 1.0) as f32;
        }
    }
    let mut q = vec![[0.0f32; 4]; dt.tet_slots()];
    for t in dt.live() {
        for f in 0..4 {
            let n = dt.adjacent(t as usize)[f];
            let g = dt
                .adjacent(n as usize)
                .iter()
                .position(|&x| x == t)
                .expect("link");
            q[t as usize][f] = 1.0 - side_cos[t as usize][f].min(side_cos[n as usize][g]);
        }
    }
    q
}

fn normal(t: &[[f64; 3]; 3]) -> [f64; 3] {
    let u = [t[1][0] - t[0][0], t[1][1] - t[0][1], t[1][2] - t[0][2]];
    let v = [t[2][0] - t[0][0], t[2][1] - t[0][1], t[2][2] - t[0][2]];
    [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ]
}

fn circumsphere(p: &[[f64; 3]; 4]) -> Option<([f64; 3], f64)> {
    let a = p[0];
    let rel: Vec<[f64; 3]> = (1..4)
        .map(|i| [p[i][0] - a[0], p[i][1] - a[1], p[i][2] - a[2]])
        .collect();
    let sq: Vec<f64> = rel
        .iter()
        .map(|r| r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
        .collect();
    let cross = |u: [f64; 3], v: [f64; 3]| {
        [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ]
    };
    let det = rel[0][0] * cross(rel[1], rel[2])[0]
        + rel[0][1] * cross(rel[1], rel[2])[1]
        + rel[0][2] * cross(rel[1], rel[2])[2];
    if det.abs() < 1e-300 {
        return None;
    }
    let c12 = cross(rel[1], rel[2]);
    let c20 = cross(rel[2], rel[0]);
    let c01 = cross(rel[0], rel[1]);
    let o = [0, 1, 2].map(|k| (sq[0] * c12[k] + sq[1] * c20[k] + sq[2] * c01[k]) / (2.0 * det));
    let r = (o[0] * o[0] + o[1] * o[1] + o[2] * o[2]).sqrt();
    Some(([a[0] + o[0], a[1] + o[1], a[2] + o[2]], r))
}

/// What a ray from a camera vertex to a sample vertex touches.
struct Ray {
    /// The camera's first cell.
    first: u32,
    /// Facets crossed: (tet on the camera side, face index, distance from the crossing to the
    /// sample).
    crossings: Vec<(u32, usize, f64)>,
    /// The cells at [`SINK_DEPTHS`] × σ behind the sample along the ray.
    behind: [u32; SINK_DEPTHS.len()],
}

/// The sign of orient(a, b, u, w) for each edge u → w of a face that segment a→b leaves a
/// cell through (faces in [`FACE`] order, which face out of the cell).
const EXIT_SIGN: i8 = -1;

fn sign(x: f64) -> i8 {
    (x > 0.0) as i8 - (x < 0.0) as i8
}

struct Walker<'a> {
    dt: &'a Delaunay,
    incident: &'a [u32],
    around: Vec<u32>,
    seen: Vec<u32>,
    stamp: u32,
    /// The vertex whose star `around` holds (rays come grouped by sample: one flood serves
    /// all of a sample's views).
    star_of: u32,
}

impl<'a> Walker<'a> {
    fn new(dt: &'a Delaunay, incident: &'a [u32]) -> Self {
        Self {
            dt,
            incident,
            around: Vec::new(),
            seen: vec![0; dt.tet_slots()],
            stamp: 0,
            star_of: u32::MAX,
        }
    }

    fn point(&self, v: u32) -> [f64; 3] {
        self.dt.points[v as usize]
    }

    /// Tetrahedra containing vertex `v` (a flood over faces through `v`).
    fn star(&mut self, v: u32) {
        if self.star_of == v {
            return;
        }
        self.star_of = v;
        self.stamp += 1;
        self.around.clear();
        let start = self.incident[v as usize];
        self.around.push(start);
        self.seen[start as usize] = self.stamp;
        let mut k = 0;
        while k < self.around.len() {
            let t = self.around[k];
            k += 1;
            let verts = self.dt.tet(t as usize);
            for f in 0..4 {
                if verts[f] == v {
                    continue; // the face opposite v does not contain v
                }
                let n = self.dt.adjacent(t as usize)[f];
                if self.seen[n as usize] != self.stamp {
                    self.seen[n as usize] = self.stamp;
                    self.around.push(n);
                }
            }
        }
    }

    /// The corners of face f of tet t in [`FACE`] order, or `None` for a hull face's
    /// infinite tet.
    fn face_points(&self, t: u32, f: usize) -> Option<[[f64; 3]; 3]> {
        let v = self.dt.tet(t as usize);
        let tri = FACE[f].map(|k| v[k]);
        (!tri.contains(&INFINITE)).then(|| tri.map(|x| self.point(x)))
    }

    /// Does the segment a→b pass through facet f of tet t (vertices of the facet in `FACE`
    /// order, which faces away from the tet)? Degenerate contacts (through an edge or vertex)
    /// count, so some facet is always found.
    fn crosses(&self, a: &[f64; 3], b: &[f64; 3], t: u32, f: usize) -> bool {
        let Some([p, q, r]) = self.face_points(t, f) else {
            return false;
        };
        // b must be beyond (or on) the facet plane.
        if orient(&p, &q, &r, b) > 0.0 {
            return false;
        }
        let s1 = orient(a, b, &p, &q);
        let s2 = orient(a, b, &q, &r);
        let s3 = orient(a, b, &r, &p);
        (s1 >= 0.0 && s2 >= 0.0 && s3 >= 0.0) || (s1 <= 0.0 && s2 <= 0.0 && s3 <= 0.0)
    }

    /// Does segment a→b leave tet t through the inside of face f (all three edge
    /// orientations nonzero, with the sign of an exit)?
    fn strict_exit(&self, a: &[f64; 3], b: &[f64; 3], t: u32, f: usize) -> bool {
        let Some([p, q, r]) = self.face_points(t, f) else {
            return false;
        };
        [(&p, &q), (&q, &r), (&r, &p)]
            .iter()
            .all(|(u, w)| sign(orient(a, b, u, w)) == EXIT_SIGN)
    }

    /// The face segment a→b leaves tet t through, having entered it strictly inside face
    /// `entry`: the three faces left all hold the new vertex w, and the exit is the one whose
    /// two edges through w the segment passes on the exit side (the third edge, shared with
    /// the entry face, it passes on that side by construction). Three orientation tests where
    /// trying each face with [`Walker::crosses`] takes up to twelve; `None` when one is zero
    /// (the segment meets an edge through w), for the caller's general test.
    fn exit_through_new_vertex(
        &self,
        a: &[f64; 3],
        b: &[f64; 3],
        t: u32,
        entry: usize,
    ) -> Option<usize> {
        let v = self.dt.tet(t as usize);
        let w = self.point(v[entry]);
        // side[k]: the orientation of edge w → v[k].
        let mut side = [0i8; 4];
        for k in 0..4 {
            if k != entry {
                side[k] = sign(orient(a, b, &w, &self.point(v[k])));
                if side[k] == 0 {
                    return None;
                }
            }
        }
        (0..4).filter(|&g| g != entry).find(|&g| {
            // Face g's boundary runs ... → w → next ... back to prev → w.
            let tri = FACE[g];
            let j = tri
                .iter()
                .position(|&k| k == entry)
                .expect("w is on every face but one");
            let (next, prev) = (tri[(j + 1) % 3], tri[(j + 2) % 3]);
            side[next] == EXIT_SIGN && -side[prev] == EXIT_SIGN
        })
    }

    /// Distance from the crossing of line a→b with facet f of t to b.
    fn crossing_distance(&self, a: &[f64; 3], b: &[f64; 3], t: u32, f: usize) -> f64 {
        let v = self.dt.tet(t as usize);
        let [p, q, r] = FACE[f].map(|k| self.point(v[k]));
        let n = normal(&[p, q, r]);
        let dir = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let denom = n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2];
        let len = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
        if denom.abs() < 1e-300 {
            return len;
        }
        let s = (n[0] * (p[0] - a[0]) + n[1] * (p[1] - a[1]) + n[2] * (p[2] - a[2])) / denom;
        ((1.0 - s) * len).abs()
    }

    /// Walks the ray between camera vertex `c` and sample vertex `p`. The walk runs from the
    /// sample towards the camera: a sample's star is small, a camera's (a vertex seeing the
    /// whole scene) can hold thousands of tetrahedra.
    fn walk(&mut self, c: u32, p: u32, sigma: f64, max_walk: usize) -> Option<Ray> {
        let (a, b) = (self.point(c), self.point(p));
        self.star(p);
        // The sample's cell towards the camera: a tet around p containing c, or whose face
        // opposite p the ray crosses.
        let mut first = None;
        for &t in &self.around {
            let v = self.dt.tet(t as usize);
            if v.contains(&c) {
                first = Some((t, None));
                break;
            }
            let Some(i) = v.iter().position(|&x| x == p) else {
                continue;
            };
            if self.crosses(&b, &a, t, i) {
                first = Some((t, Some(i)));
                break;
            }
        }
        let (at_sample, mut exit) = first?;
        let mut crossings = Vec::new();
        let mut cur = at_sample;
        let mut steps = 0;
        // Whether the segment crossed the last face strictly inside (no edge orientation
        // zero): then the next cell's exit follows from the three edges through its new vertex.
        let mut strict = exit.is_some_and(|f| self.strict_exit(&b, &a, cur, f));
        while let Some(f) = exit {
            steps += 1;
            if steps > max_walk {
                return None;
            }
            let d = self.crossing_distance(&a, &b, cur, f);
            let next = self.dt.adjacent(cur as usize)[f];
            let entry = self
                .dt
                .adjacent(next as usize)
                .iter()
                .position(|&x| x == cur)
                .expect("link");
            // The weight goes on the camera-side cell's face: `next`, across `entry`.
            crossings.push((next, entry, d));
            cur = next;
            let v = self.dt.tet(cur as usize);
            if v.contains(&c) {
                break;
            }
            if v.contains(&INFINITE) {
                return None; // left the hull: cannot happen between two vertices, but be safe
            }
            exit = if strict {
                self.exit_through_new_vertex(&b, &a, cur, entry)
            } else {
                None
            };
            debug_assert!(
                exit.is_none()
                    || exit == (0..4).find(|&g| g != entry && self.crosses(&b, &a, cur, g)),
                "fast exit differs"
            );
            if exit.is_none() {
                exit = (0..4).find(|&g| g != entry && self.crosses(&b, &a, cur, g));
                strict = exit.is_some_and(|g| self.strict_exit(&b, &a, cur, g));
            }
            exit?;
        }
        // Behind the sample: the cells containing p + d·σ·dir for each depth d of
        // [`SINK_DEPTHS`], found by walking from a tet at p.
        let len = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2) + (b[2] - a[2]).powi(2)).sqrt();
        let mut behind = [0; SINK_DEPTHS.len()];
        for (cell, depth) in behind.iter_mut().zip(SINK_DEPTHS) {
            let target = [0, 1, 2].map(|k| b[k] + (b[k] - a[k]) / len * depth * sigma);
            *cell = self.locate_point(&target, at_sample, max_walk)?;
        }
        Some(Ray {
            first: cur,
            crossings,
            behind,
        })
    }

    /// The tetrahedron containing a point (an infinite one when it is outside the hull).
    fn locate_point(&self, q: &[f64; 3], start: u32, max_walk: usize) -> Option<u32> {
        let mut t = start;
        for step in 0..max_walk {
            let v = self.dt.tet(t as usize);
            if v.contains(&INFINITE) {
                return Some(t);
            }
            let mut moved = false;
            for k in 0..4 {
                let i = (k + step) % 4;
                let mut w = v.map(|x| self.point(x));
                w[i] = *q;
                if orient(&w[0], &w[1], &w[2], &w[3]) < 0.0 {
                    t = self.dt.adjacent(t as usize)[i];
                    moved = true;
                    break;
                }
            }
            if !moved {
                return Some(t);
            }
        }
        None
    }
}
