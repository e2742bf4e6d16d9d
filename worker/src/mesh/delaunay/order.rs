//! Insertion order: BRIO rounds, each sorted along a Hilbert curve, so that consecutive
//! insertions are close and the point-location walk stays short.

/// BRIO: random rounds of doubling size, each sorted along a Hilbert curve over the points'
/// bounding box.
pub(super) fn insertion_order(points: &[[f64; 3]]) -> Vec<u32> {
    let n = points.len();
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let scale: Vec<f64> = (0..3)
        .map(|k| {
            if hi[k] > lo[k] {
                ((1u64 << HILBERT_BITS) - 1) as f64 / (hi[k] - lo[k])
            } else {
                0.0
            }
        })
        .collect();
    let key = |p: &[f64; 3]| hilbert_key([0, 1, 2].map(|k| ((p[k] - lo[k]) * scale[k]) as u32));
    // Rounds: the last holds about half the points, the one before half the rest, and so on;
    // the first whatever remains once a round would hold 1000 points or fewer.
    let mut rounds = 1u32;
    let mut m = n;
    while m > 1000 {
        m /= 2;
        rounds += 1;
    }
    // Each point draws its round from a hash of its index (counted from the last round, a
    // geometric draw: the number of trailing zero bits), so keys are computed in one
    // sequential pass over the points. The round goes in the top bits of the sort key, above
    // the 48-bit Hilbert index (rounds < 32).
    let mut r: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut h = (i as u64).wrapping_add(0x2545_F491_4F6C_DD1D);
            h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            h ^= h >> 31;
            let from_end = h.trailing_zeros().min(rounds - 1);
            let round = (rounds - 1 - from_end) as u64;
            ((round << 58) | key(p), i as u32)
        })
        .collect();
    r.sort_unstable();
    r.into_iter().map(|(_, i)| i).collect()
}

/// Bits per axis of the Hilbert grid: 2¹⁶ cells a side is far finer than the point spacing
/// where the order matters, and fewer bits make the key cheaper.
const HILBERT_BITS: u32 = 16;

/// Hilbert-curve index of a point on a 2¹⁶ grid (Skilling's transpose algorithm).
fn hilbert_key(mut x: [u32; 3]) -> u64 {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hilbert_neighbours_are_adjacent_cells() {
        // Consecutive Hilbert keys on a small grid are face-adjacent cells.
        let n = 8u32;
        let mut cells: Vec<(u64, [u32; 3])> = Vec::new();
        for x in 0..n {
            for y in 0..n {
                for z in 0..n {
                    let s = 1 << 13; // the 8³ corner of the 2¹⁶ grid, each cell 2¹³ wide
                    cells.push((hilbert_key([x * s, y * s, z * s]), [x, y, z]));
                }
            }
        }
        cells.sort();
        for w in cells.windows(2) {
            let d: u32 = (0..3).map(|k| w[0].1[k].abs_diff(w[1].1[k])).sum();
            assert_eq!(d, 1, "{:?} -> {:?}", w[0].1, w[1].1);
        }
    }
}
