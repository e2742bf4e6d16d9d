//! Insertion order: BRIO rounds, each sorted along a Hilbert curve, so that consecutive
//! insertions are close and the point-location walk stays short. The same sort merges exact
//! duplicates: equal points get equal keys, so they end up next to each other.

/// The distinct points in insertion order, and for each input point its index among them.
pub(super) struct Ordered {
    pub points: Vec<[f64; 3]>,
    pub vertex_of_input: Vec<u32>,
}

/// BRIO: random rounds of doubling size, each sorted along a Hilbert curve over the points'
/// bounding box; exact duplicates (`-0.0` equal to `0.0`) become one point. Inputs must be
/// finite.
pub(super) fn order_and_merge(input: &[[f64; 3]]) -> Ordered {
    let n = input.len();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in input {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let scale: [f64; 3] = std::array::from_fn(|k| {
        if hi[k] > lo[k] {
            ((1u64 << HILBERT_BITS) - 1) as f64 / (hi[k] - lo[k])
        } else {
            0.0
        }
    });
    // Rounds: the last holds about half the points, the one before half the rest, and so on;
    // the first whatever remains once a round would hold 1000 points or fewer.
    let mut rounds = 1u32;
    let mut m = n;
    while m > 1000 {
        m /= 2;
        rounds += 1;
    }
    // Each point draws its round from a hash of its coordinates (counted from the last round,
    // a geometric draw: the number of trailing zero bits), so equal points draw the same round
    // and keys are computed in one sequential pass. The round goes in the top bits of the sort
    // key, above the 48-bit Hilbert index (rounds < 32).
    let curve = HilbertTable::get();
    let mut r: Vec<(u64, u32)> = input
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let p = canonical(p);
            let cell = [0, 1, 2].map(|k| ((p[k] - lo[k]) * scale[k]) as u32);
            let from_end = coordinate_hash(&p).trailing_zeros().min(rounds - 1);
            let round = (rounds - 1 - from_end) as u64;
            ((round << 58) | curve.key(cell), i as u32)
        })
        .collect();
    r.sort_unstable();
    let mut points: Vec<[f64; 3]> = Vec::with_capacity(n);
    let mut vertex_of_input = vec![0u32; n];
    let mut s = 0;
    while s < r.len() {
        let mut e = s + 1;
        while e < r.len() && r[e].0 == r[s].0 {
            e += 1;
        }
        let run = &mut r[s..e];
        let first = points.len();
        if run.len() > 16 {
            // Many points in one grid cell (a far outlier squeezes the grid): order them by
            // coordinates so duplicates are adjacent instead of comparing all pairs.
            run.sort_unstable_by(|a, b| {
                let (pa, pb) = (
                    canonical(&input[a.1 as usize]),
                    canonical(&input[b.1 as usize]),
                );
                (pa[0].total_cmp(&pb[0]))
                    .then(pa[1].total_cmp(&pb[1]))
                    .then(pa[2].total_cmp(&pb[2]))
                    .then(a.1.cmp(&b.1))
            });
            for &(_, i) in run.iter() {
                let p = canonical(&input[i as usize]);
                if points.len() == first || points.last() != Some(&p) {
                    points.push(p);
                }
                vertex_of_input[i as usize] = points.len() as u32 - 1;
            }
        } else {
            for &(_, i) in run.iter() {
                let p = canonical(&input[i as usize]);
                let id = match points[first..].iter().position(|q| *q == p) {
                    Some(k) => first + k,
                    None => {
                        points.push(p);
                        points.len() - 1
                    }
                };
                vertex_of_input[i as usize] = id as u32;
            }
        }
        s = e;
    }
    Ordered {
        points,
        vertex_of_input,
    }
}

/// The point with `-0.0` replaced by `0.0`, so that equal points have equal bits.
#[inline(always)]
fn canonical(p: &[f64; 3]) -> [f64; 3] {
    [p[0] + 0.0, p[1] + 0.0, p[2] + 0.0]
}

/// A well-mixed 64-bit hash of a point's bits (SplitMix64's finalizer over a linear mix).
#[inline(always)]
fn coordinate_hash(p: &[f64; 3]) -> u64 {
    let mut h = p[0]
        .to_bits()
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(p[1].to_bits().wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(p[2].to_bits().wrapping_mul(0x1656_67B1_9E37_79F9))
        .wrapping_add(0x2545_F491_4F6C_DD1D);
    h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^ (h >> 31)
}

/// Bits per axis of the Hilbert grid: 2¹⁶ cells a side is far finer than the point spacing
/// where the order matters, and fewer bits make the key cheaper.
const HILBERT_BITS: u32 = 16;

/// Hilbert-curve index of a point on a 2¹⁶ grid (Skilling's transpose algorithm), without
/// branches: the branchy form mispredicts about half its 60 data-dependent tests, which made
/// the keys cost more than the sort.
#[inline]
fn skilling_key(mut x: [u32; 3]) -> u64 {
    const BITS: u32 = HILBERT_BITS;
    let m = 1u32 << (BITS - 1);
    // Inverse undo of excess work: where bit q of x[i] is set, invert the low bits of x[0];
    // elsewhere exchange the low bits of x[0] and x[i].
    let mut q = m;
    while q > 1 {
        let p = q - 1;
        for i in 0..3 {
            let set = ((x[i] & q) != 0) as u32;
            let mask = set.wrapping_neg();
            let t = (x[0] ^ x[i]) & p & !mask;
            x[0] ^= (p & mask) | t;
            x[i] ^= t;
        }
        q >>= 1;
    }
    // Gray encode.
    x[1] ^= x[0];
    x[2] ^= x[1];
    let mut t = 0;
    let mut q = m;
    while q > 1 {
        t ^= (q - 1) & (((x[2] & q) != 0) as u32).wrapping_neg();
        q >>= 1;
    }
    // Interleave the transposed bits, most significant first: bit b of x[0], x[1], x[2] goes
    // to bit 3b + 2, 3b + 1, 3b.
    (spread3(x[0] ^ t) << 2) | (spread3(x[1] ^ t) << 1) | spread3(x[2] ^ t)
}

/// The Hilbert curve as a state machine: at each level a cell's octant (one bit per axis)
/// gives the key's next three bits and the orientation of the curve inside that octant.
/// Sixteen table lookups instead of [`skilling_key`]'s long serial chain of bit operations
/// (which made the keys cost ~5 % of a whole tetrahedralization).
///
/// The table is read off [`skilling_key`] itself: a state is identified by the order in which
/// the curve visits the eight octants of a cell (a curve orientation is determined by it), and
/// the states are found by following octants down from the whole grid. Tests check the table
/// gives [`skilling_key`]'s keys.
struct HilbertTable {
    /// `next[state][octant]`: (three key bits, state inside that octant).
    next: Vec<[(u8, u8); 8]>,
}

impl HilbertTable {
    fn get() -> &'static HilbertTable {
        static TABLE: std::sync::OnceLock<HilbertTable> = std::sync::OnceLock::new();
        TABLE.get_or_init(HilbertTable::derive)
    }

    fn derive() -> HilbertTable {
        const BITS: u32 = HILBERT_BITS;
        // A cell at `depth` levels below the whole grid, as the grid coordinates of its low
        // corner; `digits` the key bits its octants get at the next level.
        let digits = |corner: [u32; 3], depth: u32| -> [u8; 8] {
            let shift = BITS - 1 - depth;
            std::array::from_fn(|o| {
                let x = [0, 1, 2].map(|k| corner[k] | (((o as u32 >> (2 - k)) & 1) << shift));
                ((skilling_key(x) >> (3 * shift)) & 7) as u8
            })
        };
        let mut orders: Vec<[u8; 8]> = vec![digits([0; 3], 0)];
        let mut next: Vec<[(u8, u8); 8]> = Vec::new();
        // Each state's representative cell, followed down one level per state found.
        let mut cells: Vec<([u32; 3], u32)> = vec![([0; 3], 0)];
        let mut s = 0;
        while s < orders.len() {
            let (corner, depth) = cells[s];
            assert!(depth + 1 < BITS, "Hilbert states not closed");
            let shift = BITS - 1 - depth;
            let mut row = [(0u8, 0u8); 8];
            for o in 0..8 {
                let child = [0, 1, 2].map(|k| corner[k] | (((o as u32 >> (2 - k)) & 1) << shift));
                let order = digits(child, depth + 1);
                let id = match orders.iter().position(|x| *x == order) {
                    Some(id) => id,
                    None => {
                        orders.push(order);
                        cells.push((child, depth + 1));
                        orders.len() - 1
                    }
                };
                row[o] = (orders[s][o], id as u8);
            }
            next.push(row);
            s += 1;
        }
        HilbertTable { next }
    }

    /// The Hilbert index of a cell of the 2¹⁶ grid: equal to [`skilling_key`].
    #[inline]
    fn key(&self, x: [u32; 3]) -> u64 {
        let mut state = 0usize;
        let mut key = 0u64;
        for b in (0..HILBERT_BITS).rev() {
            let o = (((x[0] >> b) & 1) << 2 | ((x[1] >> b) & 1) << 1 | ((x[2] >> b) & 1)) as usize;
            let (d, n) = self.next[state][o];
            key = (key << 3) | d as u64;
            state = n as usize;
        }
        key
    }
}

/// The low 16 bits of `v` spread out to every third bit.
#[inline(always)]
fn spread3(v: u32) -> u64 {
    let mut x = (v & 0xFFFF) as u64;
    x = (x | (x << 32)) & 0x001F_0000_0000_FFFF;
    x = (x | (x << 16)) & 0x001F_0000_FF00_00FF;
    x = (x | (x << 8)) & 0x100F_00F0_0F00_F00F;
    x = (x | (x << 4)) & 0x10C3_0C30_C30C_30C3;
    x = (x | (x << 2)) & 0x1249_2492_4924_9249;
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The straightforward (branchy) form of [`skilling_key`], as its reference.
    fn hilbert_key_reference(mut x: [u32; 3]) -> u64 {
        const BITS: u32 = HILBERT_BITS;
        let m = 1u32 << (BITS - 1);
        // Inverse undo of excess work.
        let mut q = m;
        while q > 1 {
            let p = q - 1;
            for i in 0..3 {
                if x[i] & q != 0 {
                    x[0] ^= p;
                } else {
                    let t = (x[0] ^ x[i]) & p;
                    x[0] ^= t;
                    x[i] ^= t;
                }
            }
            q >>= 1;
        }
        // Gray encode.
        for i in 1..3 {
            x[i] ^= x[i - 1];
        }
        let mut t = 0;
        let mut q = m;
        while q > 1 {
            if x[2] & q != 0 {
                t ^= q - 1;
            }
            q >>= 1;
        }
        for v in x.iter_mut() {
            *v ^= t;
        }
        // Interleave the transposed bits, most significant first.
        let mut key = 0u64;
        for b in (0..BITS).rev() {
            for v in &x {
                key = (key << 1) | ((v >> b) & 1) as u64;
            }
        }
        key
    }

    #[test]
    fn hilbert_neighbours_are_adjacent_cells() {
        // Consecutive Hilbert keys on a small grid are face-adjacent cells.
        let n = 8u32;
        let mut cells: Vec<(u64, [u32; 3])> = Vec::new();
        for x in 0..n {
            for y in 0..n {
                for z in 0..n {
                    let s = 1 << 13; // the 8³ corner of the 2¹⁶ grid, each cell 2¹³ wide
                    cells.push((skilling_key([x * s, y * s, z * s]), [x, y, z]));
                }
            }
        }
        cells.sort();
        for w in cells.windows(2) {
            let d: u32 = (0..3).map(|k| w[0].1[k].abs_diff(w[1].1[k])).sum();
            assert_eq!(d, 1, "{:?} -> {:?}", w[0].1, w[1].1);
        }
    }

    #[test]
    fn branchless_key_matches_reference() {
        let mut rng = comvs_core::testing::Rng::new(0x2468);
        let mut next = || rng.next_u64();
        let edges = [0, 1, 0x7FFF, 0x8000, 0xFFFE, 0xFFFF];
        for &a in &edges {
            for &b in &edges {
                for &c in &edges {
                    let x = [a, b, c];
                    assert_eq!(skilling_key(x), hilbert_key_reference(x));
                    assert_eq!(HilbertTable::get().key(x), hilbert_key_reference(x));
                }
            }
        }
        for _ in 0..100_000 {
            let r = next();
            let x = [
                r as u32 & 0xFFFF,
                (r >> 16) as u32 & 0xFFFF,
                (r >> 32) as u32 & 0xFFFF,
            ];
            assert_eq!(skilling_key(x), hilbert_key_reference(x), "{x:?}");
            assert_eq!(
                HilbertTable::get().key(x),
                hilbert_key_reference(x),
                "{x:?}"
            );
        }
    }

    #[test]
    fn merge_maps_every_input_to_its_distinct_point() {
        // Duplicates spread over the input, a signed zero, and a far outlier that puts most
        // points into one grid cell (the long-run path).
        let mut input: Vec<[f64; 3]> = Vec::new();
        for i in 0..3000 {
            let f = i as f64;
            input.push([(f * 0.37).sin(), (f * 0.11).cos(), (f * 0.05).sin() * 1e-9]);
        }
        let copies: Vec<[f64; 3]> = input.iter().step_by(7).copied().collect();
        input.extend(copies);
        input.push([0.0, 0.0, 0.0]);
        input.push([-0.0, 0.0, -0.0]);
        input.push([1e12, -1e12, 1e12]);
        let o = order_and_merge(&input);
        assert_eq!(o.vertex_of_input.len(), input.len());
        for (i, &v) in o.vertex_of_input.iter().enumerate() {
            assert_eq!(o.points[v as usize], canonical(&input[i]), "input {i}");
        }
        let mut distinct: Vec<[u64; 3]> = input
            .iter()
            .map(|p| canonical(p).map(f64::to_bits))
            .collect();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(o.points.len(), distinct.len());
        // Deterministic.
        let again = order_and_merge(&input);
        assert_eq!(again.points, o.points);
        assert_eq!(again.vertex_of_input, o.vertex_of_input);
    }
}
