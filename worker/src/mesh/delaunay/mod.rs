//! 3D Delaunay tetrahedralization by incremental Bowyer–Watson insertion (ARCHITECTURE.md, "Meshing").
//!
//! - Exact predicates: an inline semi-static floating-point filter decides almost every test,
//!   the exact adaptive `robust::orient3d` / `robust::insphere` the rest.
//! - An infinite vertex ([`INFINITE`]) closes the convex hull: each hull face has an infinite
//!   tetrahedron, so every tetrahedron has four neighbours.
//! - Insertion order: BRIO rounds, each sorted along a Hilbert curve, so point location by a
//!   visibility walk from the previous insertion is short.
//! - Degenerate input: conflicts are strict (a point *on* a circumsphere is not in conflict),
//!   which keeps every cavity star-shaped around the new point, so co-spherical, co-planar and
//!   grid inputs produce a valid triangulation whose circumspheres contain no point strictly
//!   inside. Exact duplicates are merged before insertion. All-coplanar input is an error.
//! - Storage is flat: one 32-byte record per tetrahedron slot holds its four vertex ids
//!   ([`Delaunay::tet`]) and the four tetrahedra across the faces opposite them
//!   ([`Delaunay::adjacent`]); all tetrahedra are positively oriented
//!   (`orient3d(v0, v1, v2, v3) > 0`, with the infinite vertex standing for a point beyond the
//!   hull face it closes).

mod order;
pub(crate) mod predicates;

use order::{Ordered, order_and_merge};
use predicates::{Insphere, Scalar, orient3d_filtered};

/// The vertex at infinity.
pub const INFINITE: u32 = u32::MAX;
const NONE: u32 = u32::MAX;
/// Slot states: a live tetrahedron, a free slot, and the marks of an insertion in progress
/// (in the cavity; tested and not in conflict), which are cleared before it returns.
const ALIVE: u8 = 0;
const DEAD: u8 = 1;
const CAVITY: u8 = 2;
const TESTED: u8 = 3;

/// One tetrahedron: `v` its vertices, `n[i]` the tetrahedron across the face opposite `v[i]`.
#[derive(Clone, Copy)]
#[repr(C, align(32))]
struct Cell {
    v: [u32; 4],
    n: [u32; 4],
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DelaunayError {
    #[error("need at least 4 distinct points, got {0}")]
    TooFewPoints(usize),
    #[error("point {index} is not finite: {point:?}")]
    NonFinite { index: usize, point: [f64; 3] },
    #[error("all {0} points are coplanar: there is no tetrahedralization")]
    Coplanar(usize),
}

pub struct Delaunay {
    /// Distinct input points; vertex ids index this.
    pub points: Vec<[f64; 3]>,
    /// For each input point, its vertex id (duplicates share one).
    pub vertex_of_input: Vec<u32>,
    /// Tetrahedron slots: vertices and neighbours together, so a visit touches one cache line.
    cells: Vec<Cell>,
    /// Dead tetrahedra (removed by later insertions) whose slots are reused.
    free: Vec<u32>,
    /// Per slot: [`ALIVE`], [`DEAD`], or an insertion mark. One byte, so the array stays small
    /// enough to be cached.
    state: Vec<u8>,
    scratch: Scratch,
}

#[derive(Default)]
struct Scratch {
    cavity: Vec<u32>,
    /// Faces through the new point waiting for their partner, keyed by their edge opposite
    /// the point (see [`Delaunay::link_around`]).
    open: Vec<OpenFace>,
    /// Which insertion the entries of `open` belong to: older ones are empty slots.
    stamp: u32,
    /// New tetrahedra to create: vertices, face towards the outside, outer neighbour and its
    /// face (24 bytes: this is written and read once per new tetrahedron).
    outer: Vec<([u32; 4], u32, u8, u8)>,
}

/// A face through the new point: its edge opposite the point (`[lo, hi]`), its tetrahedron
/// and which face of it it is, and the insertion (`stamp`) that wrote it.
#[derive(Clone, Copy, Default)]
struct OpenFace {
    edge: [u32; 2],
    tet: u32,
    face: u16,
    stamp: u16,
}

/// The current insertion's view of [`Scratch::open`].
#[derive(Clone, Copy)]
struct Table {
    stamp: u16,
}

/// The face of a tetrahedron with neighbours `n` that faces `t` (exactly one does), without
/// branches: which face it is is unpredictable.
#[inline(always)]
fn back_link(n: [u32; 4], t: u32) -> usize {
    debug_assert_eq!(n.iter().filter(|&&x| x == t).count(), 1, "neighbour link");
    ((n[1] == t) as usize) | (((n[2] == t) as usize) << 1) | ((n[3] == t) as usize * 3)
}

/// `AROUND[ip]`: for a tetrahedron whose vertex `ip` is the new point, its three faces
/// through that point as (opposite vertex `i`, the other two vertices `a`, `b`).
const AROUND: [[(u8, u8, u8); 3]; 4] = {
    let mut t = [[(0u8, 0u8, 0u8); 3]; 4];
    let mut ip = 0;
    while ip < 4 {
        let mut m = 0;
        let mut i = 0;
        while i < 4 {
            if i != ip {
                // The two indices other than ip and i, in increasing order.
                let mut e = [0u8; 2];
                let (mut q, mut k) = (0, 0);
                while k < 4 {
                    if k != ip && k != i {
                        e[q] = k as u8;
                        q += 1;
                    }
                    k += 1;
                }
                t[ip][m] = (i as u8, e[0], e[1]);
                m += 1;
            }
            i += 1;
        }
        ip += 1;
    }
    t
};

/// The face opposite each vertex, ordered so that its right-hand normal points out of a
/// positive tetrahedron: `orient3d(face, opposite vertex) > 0`.
pub const FACE: [[usize; 3]; 4] = [[1, 3, 2], [0, 2, 3], [0, 3, 1], [0, 1, 2]];

impl Delaunay {
    /// Tetrahedralizes `input`. Non-finite points are an error; duplicates are merged.
    pub fn build(input: &[[f64; 3]]) -> Result<Delaunay, DelaunayError> {
        Self::build_with(input, true)
    }

    /// [`Delaunay::build`], with the AVX2-compiled insertion used where the CPU has it and
    /// `simd` allows (tests compare the two).
    fn build_with(input: &[[f64; 3]], simd: bool) -> Result<Delaunay, DelaunayError> {
        if let Some((index, point)) = input
            .iter()
            .enumerate()
            .find(|(_, p)| p.iter().any(|c| !c.is_finite()))
        {
            return Err(DelaunayError::NonFinite {
                index,
                point: *point,
            });
        }
        // One sort orders the points for insertion and merges exact duplicates; vertex ids
        // number the points in insertion order, so that points touched together sit together
        // in memory.
        let Ordered {
            points,
            vertex_of_input,
        } = order_and_merge(input);
        if points.len() < 4 {
            return Err(DelaunayError::TooFewPoints(points.len()));
        }
        let mut dt = Delaunay {
            points,
            vertex_of_input,
            cells: Vec::new(),
            free: Vec::new(),
            state: Vec::new(),
            scratch: Scratch::default(),
        };
        // About 6.7 tetrahedra per point in 3D (uniform and surface samples alike): reserving
        // avoids re-copying the slots as they grow; pages never touched cost no memory.
        let slots = dt.points.len() * 7 + 64;
        dt.cells.reserve(slots);
        dt.state.reserve(slots);
        let first = dt.initial_tetrahedron()?;
        #[cfg(not(target_arch = "x86_64"))]
        let _ = simd;
        #[cfg(target_arch = "x86_64")]
        if simd && std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has the features the function is compiled for.
            unsafe { dt.insert_all_avx2(first) };
            return Ok(dt);
        }
        dt.insert_all::<Scalar>(first);
        Ok(dt)
    }

    /// Inserts every vertex but the first tetrahedron's, in order.
    #[inline(always)]
    fn insert_all<K: Insphere>(&mut self, first: [u32; 4]) {
        let mut hint = 0u32;
        for v in 0..self.points.len() as u32 {
            if first.contains(&v) {
                continue;
            }
            hint = self.insert::<K>(v, hint);
        }
    }

    /// [`Delaunay::insert_all`] compiled for AVX2 (the insertion is inlined into it), with the
    /// vectorised in-sphere test; the arithmetic is the same operation for operation (no fused
    /// multiply-adds), so the result is too.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn insert_all_avx2(&mut self, first: [u32; 4]) {
        self.insert_all::<predicates::Avx2>(first)
    }

    /// Number of tetrahedron slots, live or not: ids are below this.
    pub fn tet_slots(&self) -> usize {
        self.cells.len()
    }

    /// The four vertices of tetrahedron `t` (a slot id, as from [`Delaunay::live`]).
    #[inline]
    pub fn tet(&self, t: usize) -> [u32; 4] {
        self.cells[t].v
    }

    /// The tetrahedra across the faces of `t`: entry `i` is across the face opposite vertex `i`
    /// ([`FACE`]).
    #[inline]
    pub fn adjacent(&self, t: usize) -> [u32; 4] {
        self.cells[t].n
    }

    pub fn vertex_count(&self) -> usize {
        self.points.len()
    }

    /// Ids of live tetrahedra.
    pub fn live(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.cells.len() as u32).filter(|&t| self.state[t as usize] != DEAD)
    }

    pub fn is_infinite(&self, t: u32) -> bool {
        self.cells[t as usize].v.contains(&INFINITE)
    }

    /// Number of live finite tetrahedra.
    pub fn finite_count(&self) -> usize {
        self.live().filter(|&t| !self.is_infinite(t)).count()
    }

    #[inline]
    fn orient(&self, a: u32, b: u32, c: u32, d: u32) -> f64 {
        orient3d_filtered(self.point(a), self.point(b), self.point(c), self.point(d))
    }

    // Unchecked access for the insertion's inner loops, where bounds checks were ~5 % of the
    // instructions. Every id used there comes from the structure itself: a neighbour link is
    // always a slot below `cells.len()` (slots are never removed), and a finite vertex id is
    // below `points.len()`. Debug builds (the tests) check both.

    #[inline(always)]
    fn cell(&self, t: u32) -> &Cell {
        debug_assert!((t as usize) < self.cells.len(), "tetrahedron {t}");
        // SAFETY: see above; `t` is a slot id.
        unsafe { self.cells.get_unchecked(t as usize) }
    }

    #[inline(always)]
    fn cell_mut(&mut self, t: u32) -> &mut Cell {
        debug_assert!((t as usize) < self.cells.len(), "tetrahedron {t}");
        // SAFETY: as for `cell`.
        unsafe { self.cells.get_unchecked_mut(t as usize) }
    }

    #[inline(always)]
    fn state_of(&self, t: u32) -> u8 {
        debug_assert!((t as usize) < self.state.len(), "tetrahedron {t}");
        // SAFETY: `state` has one entry per slot.
        unsafe { *self.state.get_unchecked(t as usize) }
    }

    #[inline(always)]
    fn set_state(&mut self, t: u32, st: u8) {
        debug_assert!((t as usize) < self.state.len(), "tetrahedron {t}");
        // SAFETY: as for `state_of`.
        unsafe { *self.state.get_unchecked_mut(t as usize) = st }
    }

    #[inline(always)]
    fn point(&self, v: u32) -> &[f64; 3] {
        debug_assert!((v as usize) < self.points.len(), "vertex {v}");
        // SAFETY: callers pass finite vertex ids of live tetrahedra.
        unsafe { self.points.get_unchecked(v as usize) }
    }

    /// Four non-coplanar points, as the first (positive) tetrahedron plus its four infinite ones.
    fn initial_tetrahedron(&mut self) -> Result<[u32; 4], DelaunayError> {
        let n = self.points.len();
        // The first points are the first BRIO round, a random sample spread over the input:
        // they almost always hold a well-shaped tetrahedron, and only an input that is
        // coplanar there needs the search over all points (which also proves coplanarity).
        let [a, b, c, d] = match self.spread_tetrahedron(n.min(1024)) {
            Some(tet) => tet,
            None => self
                .spread_tetrahedron(n)
                .ok_or(DelaunayError::Coplanar(n))?,
        };
        let o = self.orient(a, b, c, d);
        let tet = if o > 0.0 { [a, b, c, d] } else { [b, a, c, d] };
        let t0 = self.new_tet(tet);
        let mut infinite = [0u32; 4];
        for i in 0..4 {
            // Face i seen from outside: replace vertex i by ∞ and swap two others.
            let mut v = tet;
            v[i] = INFINITE;
            let (j, k) = ((i + 1) % 4, (i + 2) % 4);
            v.swap(j, k);
            infinite[i] = self.new_tet(v);
        }
        let mut all = vec![t0];
        all.extend(infinite);
        self.link(&all);
        Ok(tet)
    }

    /// Four of the first `count` points that span a tetrahedron, far apart: point 0, the one
    /// farthest from it, the one farthest from their line, the one farthest from their plane.
    fn spread_tetrahedron(&self, count: usize) -> Option<[u32; 4]> {
        let pts = &self.points[..count];
        let argmax = |f: &dyn Fn(&[f64; 3]) -> f64| {
            let mut best = (0u32, f64::NEG_INFINITY);
            for (i, p) in pts.iter().enumerate() {
                let v = f(p);
                if v > best.1 {
                    best = (i as u32, v);
                }
            }
            best
        };
        let a = 0u32;
        let pa = pts[0];
        let (b, _) = argmax(&|p| dist2(&pa, p));
        let pb = pts[b as usize];
        let (c, area) = argmax(&|p| cross_norm2(&pa, &pb, p));
        if area <= 0.0 {
            return None;
        }
        let pc = pts[c as usize];
        let (d, volume) = argmax(&|p| orient3d_filtered(&pa, &pb, &pc, p).abs());
        (volume > 0.0).then_some([a, b, c, d])
    }

    fn new_tet(&mut self, v: [u32; 4]) -> u32 {
        self.new_cell(Cell { v, n: [NONE; 4] })
    }

    #[inline(always)]
    fn new_cell(&mut self, cell: Cell) -> u32 {
        if let Some(t) = self.free.pop() {
            self.cells[t as usize] = cell;
            self.state[t as usize] = ALIVE;
            t
        } else {
            self.cells.push(cell);
            self.state.push(ALIVE);
            self.cells.len() as u32 - 1
        }
    }

    /// Links the faces of the given tetrahedra that match each other.
    fn link(&mut self, tets: &[u32]) {
        let mut open: Vec<([u32; 3], u32, usize)> = Vec::new();
        for &t in tets {
            for i in 0..4 {
                let key = self.face_key(t, i);
                if let Some(k) = open.iter().position(|(f, _, _)| *f == key) {
                    let (_, u, j) = open.swap_remove(k);
                    self.cells[t as usize].n[i] = u;
                    self.cells[u as usize].n[j] = t;
                } else {
                    open.push((key, t, i));
                }
            }
        }
    }

    fn face_key(&self, t: u32, i: usize) -> [u32; 3] {
        let v = self.cells[t as usize].v;
        let mut f = FACE[i].map(|k| v[k]);
        f.sort_unstable();
        f
    }

    /// Is tetrahedron `t` in conflict with point `p` (`p` strictly inside its circumsphere,
    /// or for an infinite one, strictly beyond its hull face or on it inside its circle)?
    #[inline(always)]
    fn conflict(&self, t: u32, p: u32) -> bool {
        self.conflict_with::<Scalar>(t, p)
    }

    /// [`Delaunay::conflict`] with the in-sphere evaluation `K`.
    #[inline(always)]
    fn conflict_with<K: Insphere>(&self, t: u32, p: u32) -> bool {
        let v = self.cell(t).v;
        if v.contains(&INFINITE) {
            return self.conflict_infinite(t, p);
        }
        let pt = |i: u32| self.point(i);
        // SAFETY: `K` is `Scalar`, or `Avx2` only inside `insert_all_avx2`, which runs after
        // the CPU was found to have AVX2.
        unsafe { K::insphere(pt(v[0]), pt(v[1]), pt(v[2]), pt(v[3]), pt(p)) > 0.0 }
    }

    /// [`Delaunay::conflict`] for an infinite tetrahedron (out of line: rare and recursive).
    #[inline(never)]
    fn conflict_infinite(&self, t: u32, p: u32) -> bool {
        let v = self.cell(t).v;
        let k = v.iter().position(|&x| x == INFINITE).expect("infinite");
        let mut w = v;
        w[k] = p;
        let o = self.orient(w[0], w[1], w[2], w[3]);
        if o != 0.0 {
            return o > 0.0;
        }
        // On the hull plane: in conflict iff inside the hull face's circumcircle, which is the
        // finite neighbour's circumsphere cut by that plane.
        let n = self.cell(t).n[k];
        self.conflict(n, p)
    }

    /// A tetrahedron in conflict with `p`, by a visibility walk from `hint`.
    #[inline(always)]
    fn locate(&self, p: u32, hint: u32) -> u32 {
        let mut t = if self.state_of(hint) != DEAD {
            hint
        } else {
            self.live().next().expect("live tet")
        };
        let mut rng = (p as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        // The face of `t` the walk came in through: `p` is strictly on `t`'s side of it, so it
        // needs no test.
        let mut entry = 4;
        loop {
            let v = self.cell(t).v;
            if v.contains(&INFINITE) {
                return t;
            }
            // Random start face avoids cycling on degenerate configurations.
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let start = (rng % 4) as usize;
            let mut moved = false;
            for k in 0..4 {
                let i = (start + k) % 4;
                if i == entry {
                    continue;
                }
                let mut w = v;
                w[i] = p;
                if self.orient(w[0], w[1], w[2], w[3]) < 0.0 {
                    let n = self.cell(t).n[i];
                    entry = back_link(self.cell(n).n, t);
                    t = n;
                    moved = true;
                    break;
                }
            }
            if !moved {
                return t;
            }
        }
    }

    /// Starts loading the records of `t`'s neighbours, which the cavity search tests next.
    /// The search is bound by memory latency (a neighbour's record is usually not cached);
    /// asking for all four at once overlaps those misses instead of taking them one by one.
    #[inline(always)]
    fn prefetch_neighbours(&self, t: u32) {
        #[cfg(target_arch = "x86_64")]
        for &n in &self.cell(t).n {
            use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
            // A prefetch never faults, so an out-of-range or stale id would be harmless; every
            // id here is a live slot anyway.
            let cell = self.cells.as_ptr().wrapping_add(n as usize) as *const i8;
            let state = self.state.as_ptr().wrapping_add(n as usize) as *const i8;
            #[allow(unused_unsafe)]
            unsafe {
                _mm_prefetch::<_MM_HINT_T0>(cell);
                _mm_prefetch::<_MM_HINT_T0>(state);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = t;
    }

    /// Inserts vertex `p`; returns a new tetrahedron (the next hint).
    #[inline(always)]
    fn insert<K: Insphere>(&mut self, p: u32, hint: u32) -> u32 {
        let start = self.locate(p, hint);
        // The walk ends in the tetrahedron containing p (or an infinite one beyond whose face
        // p lies). A finite one is in conflict: p is in it and not a vertex, so strictly inside
        // its circumsphere. An infinite one is in conflict except in degenerate cases handled by
        // searching around it.
        debug_assert!(self.is_infinite(start) || self.conflict(start, p));
        let seed = if !self.is_infinite(start) || self.conflict(start, p) {
            start
        } else {
            let mut found = None;
            for i in 0..4 {
                let n = self.cell(start).n[i];
                if self.conflict(n, p) {
                    found = Some(n);
                    break;
                }
            }
            match found {
                Some(n) => n,
                None => self
                    .live()
                    .find(|&t| self.conflict(t, p))
                    .expect("some tetrahedron conflicts with a new point"),
            }
        };
        let mut sc = std::mem::take(&mut self.scratch);
        sc.cavity.clear();
        // The cavity's boundary faces, recorded as the new tetrahedra they make: each face
        // joined to p, keeping the cavity tet's orientation.
        let mut outer = std::mem::take(&mut sc.outer);
        outer.clear();
        sc.cavity.push(seed);
        self.set_state(seed, CAVITY);
        self.prefetch_neighbours(seed);
        let mut k = 0;
        while k < sc.cavity.len() {
            let t = sc.cavity[k];
            k += 1;
            for i in 0..4 {
                let n = self.cell(t).n[i];
                let st = self.state_of(n);
                if st == CAVITY {
                    continue;
                }
                if st != TESTED && self.conflict_with::<K>(n, p) {
                    self.set_state(n, CAVITY);
                    sc.cavity.push(n);
                    self.prefetch_neighbours(n);
                } else {
                    self.set_state(n, TESTED);
                    let mut v = self.cell(t).v;
                    v[i] = p;
                    outer.push((v, n, i as u8, back_link(self.cell(n).n, t) as u8));
                }
            }
        }
        // The new tetrahedra take the cavity's slots first (there are always more boundary
        // faces than cavity tetrahedra), then free or fresh ones. Each is linked to the outside
        // here and, through the faces containing p, to the others as they appear.
        let table = self.begin_linking(outer.len(), &mut sc);
        let mut last = NONE;
        for (k, &(v, n, i, j)) in outer.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            self.set_state(n, ALIVE); // clear the mark
            let mut cell = Cell { v, n: [NONE; 4] };
            cell.n[i] = n;
            let nt = match sc.cavity.get(k) {
                Some(&t) => {
                    *self.cell_mut(t) = cell;
                    self.set_state(t, ALIVE);
                    t
                }
                None => self.new_cell(cell),
            };
            self.cell_mut(n).n[j] = nt;
            self.link_around(nt, v, i, table, &mut sc.open);
            last = nt;
        }
        for &t in sc.cavity.iter().skip(outer.len()) {
            self.set_state(t, DEAD);
            self.free.push(t);
        }
        sc.outer = outer;
        self.scratch = sc;
        last
    }

    /// Prepares the table in which [`Delaunay::link_around`] pairs the faces through the new
    /// point of `count` new tetrahedra: each such face is shared by two, and is keyed by its
    /// two vertices other than the point in a small open-addressing table. Entries carry the
    /// insertion's stamp, so the table is never cleared and a matched entry is left in place
    /// (each key occurs exactly twice).
    #[inline(always)]
    fn begin_linking(&self, count: usize, sc: &mut Scratch) -> Table {
        let size = (count * 6).next_power_of_two().max(64);
        sc.stamp = sc.stamp.wrapping_add(1) & 0xFFFF;
        if sc.open.len() < size || sc.stamp == 0 {
            // Grown, or the stamps wrapped: start from a table of empty slots.
            sc.open.clear();
            sc.open.resize(size, OpenFace::default());
            sc.stamp = 1;
        }
        debug_assert!(sc.open.len().is_power_of_two());
        Table {
            stamp: sc.stamp as u16,
        }
    }

    /// Links the three faces through the new point of new tetrahedron `t` (vertices `v`, the
    /// point at `v[ip]`) to the new tetrahedra already in the table, or enters them.
    #[inline(always)]
    fn link_around(&mut self, t: u32, v: [u32; 4], ip: usize, table: Table, open: &mut [OpenFace]) {
        // The table's length is a power of two (see `begin_linking`).
        debug_assert!(open.len().is_power_of_two());
        let mask = open.len() - 1;
        for &(i, a, b) in &AROUND[ip] {
            // The face opposite `i` holds the point and the edge `a`–`b`.
            let (x, y) = (v[a as usize], v[b as usize]);
            let e = [x.min(y), x.max(y)];
            let mut h =
                (e[0].wrapping_mul(0x9E37_79B1) ^ e[1].wrapping_mul(0x85EB_CA77)) as usize & mask;
            loop {
                // SAFETY: `h` is masked to the table's power-of-two length.
                let slot = unsafe { open.get_unchecked_mut(h) };
                if slot.stamp != table.stamp {
                    *slot = OpenFace {
                        edge: e,
                        tet: t,
                        face: i as u16,
                        stamp: table.stamp,
                    };
                    break;
                }
                if slot.edge == e {
                    let (u, j) = (slot.tet, slot.face as usize);
                    self.cell_mut(t).n[i as usize] = u;
                    self.cell_mut(u).n[j] = t;
                    break;
                }
                h = (h + 1) & mask;
            }
        }
    }

    /// Checks the structure: neighbour symmetry, positive orientation of finite tetrahedra,
    /// and (when `delaunay`) that no vertex lies strictly inside a finite circumsphere of a
    /// neighbouring tetrahedron (the local Delaunay property, equivalent to the global one).
    pub fn check(&self, delaunay: bool) -> Result<(), String> {
        for t in self.live() {
            let v = self.cells[t as usize].v;
            for i in 0..4 {
                let n = self.cells[t as usize].n[i];
                if n == NONE || self.state[n as usize] == DEAD {
                    return Err(format!("tet {t} face {i}: no live neighbour"));
                }
                let j = self.cells[n as usize]
                    .n
                    .iter()
                    .position(|&x| x == t)
                    .ok_or(format!("tet {t}/{n}: asymmetric link"))?;
                if self.face_key(t, i) != self.face_key(n, j) {
                    return Err(format!("tet {t}/{n}: linked faces differ"));
                }
                if delaunay {
                    let opposite = self.cells[n as usize].v[j];
                    if opposite != INFINITE && self.conflict(t, opposite) {
                        return Err(format!(
                            "tet {t}: vertex {opposite} of neighbour {n} inside its circumsphere"
                        ));
                    }
                }
            }
            if !v.contains(&INFINITE) && self.orient(v[0], v[1], v[2], v[3]) <= 0.0 {
                return Err(format!("tet {t}: not positively oriented"));
            }
        }
        Ok(())
    }
}

fn dist2(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum()
}

fn cross_norm2(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3]) -> f64 {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let w = [
        u[1] * v[2] - u[2] * v[1],
        u[2] * v[0] - u[0] * v[2],
        u[0] * v[1] - u[1] * v[0],
    ];
    w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn avx2_and_generic_insertion_build_the_same_tetrahedra() {
        let mut rng = comvs_core::testing::Rng::new(0x5151);
        // Random points plus a grid (degenerate: many exact fallbacks).
        let mut pts: Vec<[f64; 3]> = (0..20_000)
            .map(|_| [rng.f64(), rng.f64(), rng.f64()])
            .collect();
        for i in 0..1000 {
            pts.push([(i % 10) as f64, ((i / 10) % 10) as f64, (i / 100) as f64]);
        }
        let a = Delaunay::build_with(&pts, true).unwrap();
        let b = Delaunay::build_with(&pts, false).unwrap();
        assert_eq!(a.tet_slots(), b.tet_slots());
        for t in 0..a.tet_slots() {
            assert_eq!(a.tet(t), b.tet(t), "tet {t}");
            assert_eq!(a.adjacent(t), b.adjacent(t), "tet {t}");
        }
        b.check(true).unwrap();
    }
}
