//! Mesh cleaning after extraction: non-manifold repair (edges and vertices), long-edge faces,
//! small components, spikes, small holes, light (Taubin) smoothing. The result is an oriented
//! 2-manifold, possibly with boundary ([`manifold_problems`] checks).

use comvs_core::options::CleanOptions;
use serde::Serialize;

use super::grid::PointGrid;
use super::{FixedMap, FixedSet, Mesh};

#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
pub struct CleanStats {
    pub non_manifold_removed: usize,
    pub non_manifold_vertices_split: usize,
    /// The samples' median spacing the support test used (0 when it did not run).
    pub sample_spacing: f32,
    pub unsupported_removed: usize,
    pub long_edges_removed: usize,
    pub small_components_removed: usize,
    pub holes_filled: usize,
    pub spikes_flattened: usize,
}

/// The samples a surface was built from, and a length at least their typical spacing (the
/// graph cut's σ), which bounds the search for the spacing itself.
pub struct Support<'a> {
    pub points: &'a [[f32; 3]],
    pub scale: f32,
}

impl Support<'_> {
    /// The median distance from a sample to its nearest neighbour, estimated on up to 4096
    /// samples spread over the set; `None` when most samples are farther apart than `scale`.
    pub fn spacing(&self) -> Option<f32> {
        if self.points.len() < 2 || !(self.scale > 0.0 && self.scale.is_finite()) {
            return None;
        }
        let grid = PointGrid::new(self.points, self.scale);
        let step = self.points.len().div_ceil(4096);
        let mut d: Vec<f32> = (0..self.points.len())
            .step_by(step)
            .filter_map(|i| grid.nearest_other(i))
            .collect();
        if d.len() < self.points.len().div_ceil(step) / 2 {
            return None;
        }
        let mid = d.len() / 2;
        Some(*d.select_nth_unstable_by(mid, f32::total_cmp).1)
    }
}

pub fn clean(mesh: &mut Mesh, opts: &CleanOptions, support: Option<&Support>) -> CleanStats {
    let mut stats = CleanStats {
        non_manifold_removed: remove_non_manifold(mesh),
        ..Default::default()
    };
    if let Some(s) = support
        && opts.support_factor > 0.0
        && let Some(spacing) = s.spacing()
    {
        stats.sample_spacing = spacing;
        stats.unsupported_removed =
            remove_unsupported(mesh, s.points, opts.support_factor * spacing);
    }
    stats.long_edges_removed = remove_long_edges(mesh, opts.long_edge_factor);
    // Removing faces can create new non-manifold configurations only by leaving fins; repeat.
    stats.non_manifold_removed += remove_non_manifold(mesh);
    stats.small_components_removed = remove_small_components(mesh, opts.min_component_fraction);
    stats.holes_filled = fill_small_holes(mesh, opts.max_hole_edges);
    stats.spikes_flattened = flatten_spikes(mesh);
    taubin_smooth(mesh, opts.smoothing_iterations);
    // Hole fans may touch an edge twice; settle edges, then split the remaining bow ties.
    stats.non_manifold_removed += remove_non_manifold(mesh);
    stats.non_manifold_vertices_split = split_non_manifold_vertices(mesh);
    mesh.compact();
    mesh.compute_normals();
    stats
}

/// An undirected edge: its vertices in ascending order.
pub fn edge_key(a: u32, b: u32) -> (u32, u32) {
    if a < b { (a, b) } else { (b, a) }
}

/// Undirected edge → triangles using it.
pub fn edge_faces(mesh: &Mesh) -> FixedMap<(u32, u32), Vec<u32>> {
    triangle_edge_faces(&mesh.triangles)
}

/// [`edge_faces`] of a bare triangle list (the refinement's surface).
pub fn triangle_edge_faces(triangles: &[[u32; 3]]) -> FixedMap<(u32, u32), Vec<u32>> {
    let mut m: FixedMap<(u32, u32), Vec<u32>> =
        FixedMap::with_capacity_and_hasher(triangles.len() * 3 / 2, Default::default());
    for (f, t) in triangles.iter().enumerate() {
        for k in 0..3 {
            m.entry(edge_key(t[k], t[(k + 1) % 3]))
                .or_default()
                .push(f as u32);
        }
    }
    m
}

/// Twice the triangle's area.
fn area2(mesh: &Mesh, t: &[u32; 3]) -> f32 {
    let c = mesh.triangle_cross(t);
    (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt() as f32
}

fn retain_faces(mesh: &mut Mesh, keep: &[bool]) -> usize {
    let before = mesh.triangles.len();
    let mut k = 0;
    mesh.triangles.retain(|_| {
        k += 1;
        keep[k - 1]
    });
    before - mesh.triangles.len()
}

/// Does triangle `t` run along the edge `a → b` (rather than `b → a`)?
fn runs_along(t: &[u32; 3], a: u32, b: u32) -> bool {
    (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b)
}

/// Edges shared by more than two faces keep the largest face and the largest of those that
/// run the other way along the edge (so the pair stays consistently oriented); edges whose two
/// faces run the same way keep the larger one.
pub fn remove_non_manifold(mesh: &mut Mesh) -> usize {
    let mut keep = vec![true; mesh.triangles.len()];
    for ((a, b), faces) in edge_faces(mesh) {
        if faces.len() < 2 {
            continue;
        }
        let same_way = |f: u32| runs_along(&mesh.triangles[f as usize], a, b);
        if faces.len() == 2 && same_way(faces[0]) != same_way(faces[1]) {
            continue;
        }
        let mut f = faces.clone();
        f.sort_by(|&x, &y| {
            area2(mesh, &mesh.triangles[y as usize])
                .total_cmp(&area2(mesh, &mesh.triangles[x as usize]))
        });
        let first = f[0];
        let partner = f[1..]
            .iter()
            .copied()
            .find(|&g| same_way(g) != same_way(first));
        for &x in &f[1..] {
            if Some(x) != partner {
                keep[x as usize] = false;
            }
        }
    }
    retain_faces(mesh, &keep)
}

/// Splits vertices where several fans of faces meet (a "bow tie": the faces around the vertex
/// are not one disc or half-disc): each fan after the first gets its own copy of the vertex.
/// Run after [`remove_non_manifold`], so each edge has at most two faces. Returns the number
/// of copies made.
pub fn split_non_manifold_vertices(mesh: &mut Mesh) -> usize {
    let nv = mesh.positions.len();
    // Faces around each vertex, compressed rows.
    let mut start = vec![0u32; nv + 1];
    for t in &mesh.triangles {
        for &v in t {
            start[v as usize + 1] += 1;
        }
    }
    for v in 0..nv {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut around = vec![0u32; start[nv] as usize];
    for (f, t) in mesh.triangles.iter().enumerate() {
        for &v in t {
            around[fill[v as usize] as usize] = f as u32;
            fill[v as usize] += 1;
        }
    }
    let mut copies = 0;
    let mut parent: Vec<usize> = Vec::new();
    let mut by_neighbour: Vec<(u32, usize)> = Vec::new();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for v in 0..nv {
        let faces = &around[start[v] as usize..start[v + 1] as usize];
        if faces.len() < 2 {
            continue;
        }
        // Two faces around v are in one fan when they share an edge (v, w).
        parent.clear();
        parent.extend(0..faces.len());
        by_neighbour.clear();
        for (i, &f) in faces.iter().enumerate() {
            for &w in &mesh.triangles[f as usize] {
                if w as usize == v {
                    continue;
                }
                match by_neighbour.iter().find(|(x, _)| *x == w) {
                    Some(&(_, j)) => {
                        let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                        parent[ri] = rj;
                    }
                    None => by_neighbour.push((w, i)),
                }
            }
        }
        let first = root(&mut parent, 0);
        let mut copy_of_root: Vec<(usize, u32)> = Vec::new();
        for i in 0..faces.len() {
            let r = root(&mut parent, i);
            if r == first {
                continue;
            }
            let copy = match copy_of_root.iter().find(|(x, _)| *x == r) {
                Some(&(_, c)) => c,
                None => {
                    let c = mesh.positions.len() as u32;
                    mesh.positions.push(mesh.positions[v]);
                    if let Some(&col) = mesh.colors.get(v) {
                        mesh.colors.push(col);
                    }
                    if let Some(&n) = mesh.normals.get(v) {
                        mesh.normals.push(n);
                    }
                    copy_of_root.push((r, c));
                    copies += 1;
                    c
                }
            };
            let t = &mut mesh.triangles[faces[i] as usize];
            for x in t.iter_mut() {
                if *x as usize == v {
                    *x = copy;
                }
            }
        }
    }
    copies
}

/// Problems that keep a mesh from being an oriented 2-manifold (with boundary): edges with
/// more than two faces, edges whose two faces run the same way, vertices where several fans
/// meet, and degenerate triangles (a repeated vertex). Empty when the mesh is one.
pub fn manifold_problems(mesh: &Mesh) -> Vec<String> {
    let mut problems = Vec::new();
    for (f, t) in mesh.triangles.iter().enumerate() {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            problems.push(format!("triangle {f} repeats a vertex: {t:?}"));
        }
    }
    for ((a, b), faces) in edge_faces(mesh) {
        if faces.len() > 2 {
            problems.push(format!("edge {a}-{b} has {} faces", faces.len()));
        } else if faces.len() == 2
            && runs_along(&mesh.triangles[faces[0] as usize], a, b)
                == runs_along(&mesh.triangles[faces[1] as usize], a, b)
        {
            problems.push(format!("edge {a}-{b}: its two faces run the same way"));
        }
    }
    let mut copy = mesh.clone();
    let split = split_non_manifold_vertices(&mut copy);
    if split > 0 {
        problems.push(format!("{split} vertices where several fans of faces meet"));
    }
    problems
}

/// Removes faces whose centroid or an edge midpoint has no sample within `max_distance`.
pub fn remove_unsupported(mesh: &mut Mesh, samples: &[[f32; 3]], max_distance: f32) -> usize {
    if samples.is_empty() || !(max_distance > 0.0 && max_distance.is_finite()) {
        return 0;
    }
    let grid = PointGrid::new(samples, max_distance);
    let mid = |a: [f32; 3], b: [f32; 3]| [0, 1, 2].map(|k| 0.5 * (a[k] + b[k]));
    let keep: Vec<bool> = mesh
        .triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| mesh.positions[i as usize]);
            let centroid = [0, 1, 2].map(|k| (a[k] + b[k] + c[k]) / 3.0);
            [centroid, mid(a, b), mid(b, c), mid(c, a)]
                .into_iter()
                .all(|q| grid.any_within(q))
        })
        .collect();
    retain_faces(mesh, &keep)
}

pub fn remove_long_edges(mesh: &mut Mesh, factor: f32) -> usize {
    let len = |a: u32, b: u32| {
        let (p, q) = (mesh.positions[a as usize], mesh.positions[b as usize]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let mut lengths: Vec<f32> = mesh
        .triangles
        .iter()
        .flat_map(|t| [len(t[0], t[1]), len(t[1], t[2]), len(t[2], t[0])])
        .collect();
    if lengths.is_empty() {
        return 0;
    }
    let k = (lengths.len() as f32 * 0.95) as usize;
    let k = k.min(lengths.len() - 1);
    lengths.select_nth_unstable_by(k, f32::total_cmp);
    let limit = lengths[k] * factor;
    let keep: Vec<bool> = mesh
        .triangles
        .iter()
        .map(|t| len(t[0], t[1]) <= limit && len(t[1], t[2]) <= limit && len(t[2], t[0]) <= limit)
        .collect();
    retain_faces(mesh, &keep)
}

/// Connected components over shared edges; those smaller than `fraction` of the largest go.
pub fn remove_small_components(mesh: &mut Mesh, fraction: f32) -> usize {
    let n = mesh.triangles.len();
    let ef = edge_faces(mesh);
    let mut comp = vec![u32::MAX; n];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for s in 0..n {
        if comp[s] != u32::MAX {
            continue;
        }
        let id = sizes.len() as u32;
        let mut size = 0;
        comp[s] = id;
        stack.push(s as u32);
        while let Some(f) = stack.pop() {
            size += 1;
            let t = mesh.triangles[f as usize];
            for k in 0..3 {
                for &g in &ef[&edge_key(t[k], t[(k + 1) % 3])] {
                    if comp[g as usize] == u32::MAX {
                        comp[g as usize] = id;
                        stack.push(g);
                    }
                }
            }
        }
        sizes.push(size);
    }
    let largest = sizes.iter().copied().max().unwrap_or(0);
    let min = (largest as f32 * fraction).ceil() as usize;
    let keep: Vec<bool> = comp.iter().map(|&c| sizes[c as usize] >= min).collect();
    retain_faces(mesh, &keep)
}

/// Fills boundary loops of at most `max_edges` edges with a fan, oriented like the surface.
pub fn fill_small_holes(mesh: &mut Mesh, max_edges: usize) -> usize {
    // Directed boundary edges: used once; the hole runs the other way round.
    let mut count: FixedMap<(u32, u32), u32> = FixedMap::default();
    for t in &mesh.triangles {
        for k in 0..3 {
            *count.entry(edge_key(t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    let mut next: FixedMap<u32, u32> = FixedMap::default();
    let mut ambiguous = FixedSet::default();
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if count[&edge_key(a, b)] == 1 {
                // The hole boundary goes b → a.
                if next.insert(b, a).is_some() {
                    ambiguous.insert(b);
                }
            }
        }
    }
    let mut filled = 0;
    let mut visited = FixedSet::default();
    let starts: Vec<u32> = next.keys().copied().collect();
    for s in starts {
        if visited.contains(&s) || ambiguous.contains(&s) {
            continue;
        }
        let mut loop_v = vec![s];
        let mut cur = s;
        let mut ok = false;
        while loop_v.len() <= max_edges {
            let Some(&n) = next.get(&cur) else { break };
            if ambiguous.contains(&n) {
                break;
            }
            if n == s {
                ok = true;
                break;
            }
            loop_v.push(n);
            cur = n;
        }
        for &v in &loop_v {
            visited.insert(v);
        }
        if ok && loop_v.len() >= 3 {
            for k in 1..loop_v.len() - 1 {
                mesh.triangles.push([loop_v[0], loop_v[k], loop_v[k + 1]]);
            }
            filled += 1;
        }
    }
    filled
}

fn neighbours(mesh: &Mesh) -> Vec<Vec<u32>> {
    let mut nb: Vec<Vec<u32>> = vec![Vec::new(); mesh.positions.len()];
    for t in &mesh.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if !nb[a as usize].contains(&b) {
                nb[a as usize].push(b);
            }
            if !nb[b as usize].contains(&a) {
                nb[b as usize].push(a);
            }
        }
    }
    nb
}

/// Vertices much farther from their neighbours' centroid than the neighbours are from each
/// other (needles left by the cut) move to that centroid.
pub fn flatten_spikes(mesh: &mut Mesh) -> usize {
    let nb = neighbours(mesh);
    let mut moved = 0;
    for v in 0..mesh.positions.len() {
        let ns = &nb[v];
        if ns.len() < 3 {
            continue;
        }
        let c = centroid(mesh, ns);
        let spread = ns
            .iter()
            .map(|&n| dist(mesh.positions[n as usize], c))
            .sum::<f32>()
            / ns.len() as f32;
        if dist(mesh.positions[v], c) > 3.0 * spread {
            mesh.positions[v] = c;
            moved += 1;
        }
    }
    moved
}

fn centroid(mesh: &Mesh, ns: &[u32]) -> [f32; 3] {
    let mut c = [0.0f32; 3];
    for &n in ns {
        for k in 0..3 {
            c[k] += mesh.positions[n as usize][k];
        }
    }
    c.map(|x| x / ns.len() as f32)
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Taubin λ|μ smoothing: a shrink step then an inflate step, so the volume is kept.
pub fn taubin_smooth(mesh: &mut Mesh, iterations: usize) {
    let nb = neighbours(mesh);
    for _ in 0..iterations {
        for factor in [0.5f32, -0.53] {
            let next: Vec<[f32; 3]> = (0..mesh.positions.len())
                .map(|v| {
                    let ns = &nb[v];
                    let p = mesh.positions[v];
                    if ns.is_empty() {
                        return p;
                    }
                    let c = centroid(mesh, ns);
                    [0, 1, 2].map(|k| p[k] + factor * (c[k] - p[k]))
                })
                .collect();
            mesh.positions = next;
        }
    }
}

/// True when every edge is shared by exactly two faces with opposite directions: a closed,
/// consistently oriented 2-manifold (vertex links are not checked).
pub fn is_watertight(mesh: &Mesh) -> bool {
    let mut directed: FixedMap<(u32, u32), u32> = FixedMap::default();
    for t in &mesh.triangles {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
    }
    directed
        .iter()
        .all(|(&(a, b), &n)| n == 1 && directed.get(&(b, a)) == Some(&1))
}
