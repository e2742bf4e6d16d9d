//! Exact orientation and in-sphere signs: an inline semi-static floating-point filter decides
//! almost every test, the exact adaptive `robust` predicates the rest.

use robust::Coord3D;

fn c3(p: &[f64; 3]) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// max for finite (non-NaN) values: one instruction, unlike `f64::max`.
#[inline(always)]
fn amax(a: f64, b: f64) -> f64 {
    if a > b { a } else { b }
}

/// `orient3d(a, b, c, d)` with an inline semi-static floating-point filter: the determinant of
/// the differences to `d` is evaluated in doubles and accepted when it exceeds an a-priori
/// error bound on that evaluation (a multiple of M³, M the largest difference); otherwise, or
/// when M is so small or large that underflow or overflow could void the bound, the exact
/// adaptive predicate decides. Only the sign is meaningful, and it is always exact.
///
/// Bound: each term of the expanded determinant is a product of three differences, the
/// evaluation has at most 6 roundings on any path (difference, two products, three sums), and
/// the sum of the absolute terms is at most 6·M³, so the error is below γ₆·6·M³ < 4.1e-15·M³;
/// 3e-14·M³ leaves a margin of 7.
#[inline(always)]
pub(crate) fn orient3d_filtered(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    let (adx, ady, adz) = (a[0] - d[0], a[1] - d[1], a[2] - d[2]);
    let (bdx, bdy, bdz) = (b[0] - d[0], b[1] - d[1], b[2] - d[2]);
    let (cdx, cdy, cdz) = (c[0] - d[0], c[1] - d[1], c[2] - d[2]);
    let det = adz * (bdx * cdy - cdx * bdy)
        + bdz * (cdx * ady - adx * cdy)
        + cdz * (adx * bdy - bdx * ady);
    let m = amax(
        amax(amax(adx.abs(), ady.abs()), amax(adz.abs(), bdx.abs())),
        amax(
            amax(amax(bdy.abs(), bdz.abs()), amax(cdx.abs(), cdy.abs())),
            cdz.abs(),
        ),
    );
    if m > 1e-50 && m < 1e50 {
        let bound = 3e-14 * (m * m * m);
        if det > bound || det < -bound {
            return det;
        }
    }
    orient3d_exact(a, b, c, d)
}

// The exact fallbacks stay out of line, so the filtered predicates inline into their loops.
#[cold]
#[inline(never)]
fn orient3d_exact(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3]) -> f64 {
    robust::orient3d(c3(a), c3(b), c3(c), c3(d))
}

/// `insphere(a, b, c, d, e)` (> 0: `e` strictly inside the sphere through positively oriented
/// `a, b, c, d`) with an inline semi-static filter, exact like [`orient3d_filtered`].
///
/// Bound: with L the largest lift |x − e|², the expansion along the lifted column has 4·3
/// terms lift·z·(2×2 minor), each at most L·√L·2L: at most 24·L^2.5 in absolute sum; at most 9
/// roundings on any path, so the error is below γ₉·24·L^2.5 < 2.4e-14·L^2.5. The filter accepts
/// |det| > 2e-13·L^2.5 (a margin of 8), tested squared to avoid the root. The range guard on L
/// keeps every product clear of overflow and the bound far above any underflow error.
#[inline(always)]
pub(super) fn insphere_filtered(
    a: &[f64; 3],
    b: &[f64; 3],
    c: &[f64; 3],
    d: &[f64; 3],
    e: &[f64; 3],
) -> f64 {
    let (aex, aey, aez) = (a[0] - e[0], a[1] - e[1], a[2] - e[2]);
    let (bex, bey, bez) = (b[0] - e[0], b[1] - e[1], b[2] - e[2]);
    let (cex, cey, cez) = (c[0] - e[0], c[1] - e[1], c[2] - e[2]);
    let (dex, dey, dez) = (d[0] - e[0], d[1] - e[1], d[2] - e[2]);
    let ab = aex * bey - bex * aey;
    let bc = bex * cey - cex * bey;
    let cd = cex * dey - dex * cey;
    let da = dex * aey - aex * dey;
    let ac = aex * cey - cex * aey;
    let bd = bex * dey - dex * bey;
    let abc = aez * bc - bez * ac + cez * ab;
    let bcd = bez * cd - cez * bd + dez * bc;
    let cda = cez * da + dez * ac + aez * cd;
    let dab = dez * ab + aez * bd + bez * da;
    let alift = aex * aex + aey * aey + aez * aez;
    let blift = bex * bex + bey * bey + bez * bez;
    let clift = cex * cex + cey * cey + cez * cez;
    let dlift = dex * dex + dey * dey + dez * dez;
    let det = (dlift * abc - clift * dab) + (blift * cda - alift * bcd);
    // Every difference is at most √L and every 2×2 minor at most 2L, L the largest lift.
    let l = amax(amax(alift, blift), amax(clift, dlift));
    if l > 1e-50 && l < 1e50 && det * det > 4e-26 * (l * l * l * l * l) {
        return det;
    }
    insphere_exact(a, b, c, d, e)
}

#[cold]
#[inline(never)]
fn insphere_exact(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3], e: &[f64; 3]) -> f64 {
    robust::insphere(c3(a), c3(b), c3(c), c3(d), c3(e))
}

/// An evaluation of [`insphere_filtered`]: the insertion loop is generic over it.
pub(super) trait Insphere {
    /// # Safety
    /// The CPU must have the features the implementation uses ([`Avx2`]: AVX2).
    unsafe fn insphere(a: &[f64; 3], b: &[f64; 3], c: &[f64; 3], d: &[f64; 3], e: &[f64; 3])
    -> f64;
}

/// The portable evaluation.
pub(super) struct Scalar;

impl Insphere for Scalar {
    #[inline(always)]
    unsafe fn insphere(
        a: &[f64; 3],
        b: &[f64; 3],
        c: &[f64; 3],
        d: &[f64; 3],
        e: &[f64; 3],
    ) -> f64 {
        insphere_filtered(a, b, c, d, e)
    }
}

/// The AVX2 evaluation, for code that has checked the CPU has AVX2 (the insertion compiled
/// for it).
#[cfg(target_arch = "x86_64")]
pub(super) struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Insphere for Avx2 {
    #[inline(always)]
    unsafe fn insphere(
        a: &[f64; 3],
        b: &[f64; 3],
        c: &[f64; 3],
        d: &[f64; 3],
        e: &[f64; 3],
    ) -> f64 {
        // SAFETY: the caller guarantees AVX2 (the trait method's contract).
        unsafe { insphere_filtered_avx2(a, b, c, d, e) }
    }
}

/// [`insphere_filtered`] with the four rows in the lanes of AVX registers. Every value is the
/// same operation on the same operands as in the scalar form (products and sums in the same
/// order; a lane computing −x as `v − u` where the scalar computes x as `u − v` is exact), so
/// the result is bit-identical and the filter's bound carries over. (Only the sign of an
/// intermediate zero can differ, and a zero determinant fails the filter on both paths.)
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn insphere_filtered_avx2(
    a: &[f64; 3],
    b: &[f64; 3],
    c: &[f64; 3],
    d: &[f64; 3],
    e: &[f64; 3],
) -> f64 {
    use std::arch::x86_64::*;
    // Lanes: rot1 = [1, 2, 3, 0], rot2 = [2, 3, 0, 1], rot3 = [3, 0, 1, 2].
    const ROT1: i32 = 0b00_11_10_01;
    const ROT2: i32 = 0b01_00_11_10;
    const ROT3: i32 = 0b10_01_00_11;
    // Three lanes: the masked-off fourth is never read, so nothing past a point is touched.
    let mask = _mm256_setr_epi64x(-1, -1, -1, 0);
    // SAFETY: each pointer is to three f64s, exactly the lanes the mask loads.
    let (la, lb, lc, ld, le) = unsafe {
        (
            _mm256_maskload_pd(a.as_ptr(), mask),
            _mm256_maskload_pd(b.as_ptr(), mask),
            _mm256_maskload_pd(c.as_ptr(), mask),
            _mm256_maskload_pd(d.as_ptr(), mask),
            _mm256_maskload_pd(e.as_ptr(), mask),
        )
    };
    let (ra, rb, rc, rd) = (
        _mm256_sub_pd(la, le),
        _mm256_sub_pd(lb, le),
        _mm256_sub_pd(lc, le),
        _mm256_sub_pd(ld, le),
    );
    // Transpose: x = [aex, bex, cex, dex], likewise y and z.
    let t0 = _mm256_unpacklo_pd(ra, rb); // aex bex aez bez
    let t1 = _mm256_unpackhi_pd(ra, rb); // aey bey 0 0
    let t2 = _mm256_unpacklo_pd(rc, rd); // cex dex cez dez
    let t3 = _mm256_unpackhi_pd(rc, rd); // cey dey 0 0
    let x = _mm256_permute2f128_pd::<0x20>(t0, t2);
    let y = _mm256_permute2f128_pd::<0x20>(t1, t3);
    let z = _mm256_permute2f128_pd::<0x31>(t0, t2);
    // lift = [alift, blift, clift, dlift].
    let lift = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(x, x), _mm256_mul_pd(y, y)),
        _mm256_mul_pd(z, z),
    );
    // m1 = [ab, bc, cd, da], m2 = [ac, bd, −ac, −bd].
    let m1 = _mm256_sub_pd(
        _mm256_mul_pd(x, _mm256_permute4x64_pd::<ROT1>(y)),
        _mm256_mul_pd(_mm256_permute4x64_pd::<ROT1>(x), y),
    );
    let m2 = _mm256_sub_pd(
        _mm256_mul_pd(x, _mm256_permute4x64_pd::<ROT2>(y)),
        _mm256_mul_pd(_mm256_permute4x64_pd::<ROT2>(x), y),
    );
    // t = [abc, bcd, cda, dab].
    let t = _mm256_add_pd(
        _mm256_sub_pd(
            _mm256_mul_pd(z, _mm256_permute4x64_pd::<ROT1>(m1)),
            _mm256_mul_pd(_mm256_permute4x64_pd::<ROT1>(z), m2),
        ),
        _mm256_mul_pd(_mm256_permute4x64_pd::<ROT2>(z), m1),
    );
    // q = [dlift·abc, alift·bcd, blift·cda, clift·dab]; det = (q0 − q3) + (q2 − q1).
    let q = _mm256_mul_pd(_mm256_permute4x64_pd::<ROT3>(lift), t);
    let r = _mm256_sub_pd(q, _mm256_permute4x64_pd::<ROT3>(q));
    let det = _mm_cvtsd_f64(_mm_add_sd(
        _mm256_castpd256_pd128(r),
        _mm256_extractf128_pd::<1>(r),
    ));
    // l = max(max(alift, blift), max(clift, dlift)) in some order: max is exact.
    let l2 = _mm256_max_pd(lift, _mm256_permute4x64_pd::<ROT2>(lift));
    let l = _mm_cvtsd_f64(_mm_max_sd(
        _mm256_castpd256_pd128(l2),
        _mm_unpackhi_pd(_mm256_castpd256_pd128(l2), _mm256_castpd256_pd128(l2)),
    ));
    if l > 1e-50 && l < 1e50 && det * det > 4e-26 * (l * l * l * l * l) {
        return det;
    }
    insphere_exact(a, b, c, d, e)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filtered_predicates_match_exact_signs() {
        // Random, nearly degenerate (perturbed co-spherical / co-planar) and tiny or huge
        // configurations: the filtered sign must equal the exact one.
        let mut s = 0x1234_5678_9abc_def1u64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let sgn = |x: f64| (x > 0.0) as i32 - (x < 0.0) as i32;
        for k in 0..200_000 {
            let scale = [1.0, 1e-20, 1e25, 1e-40, 1e45][k % 5];
            let mut p: Vec<[f64; 3]> = (0..5)
                .map(|_| [rnd() * scale, rnd() * scale, rnd() * scale])
                .collect();
            match k % 3 {
                // Five points near a sphere.
                1 => {
                    for q in p.iter_mut() {
                        let (u, v) = (rnd() * std::f64::consts::TAU, rnd() * std::f64::consts::PI);
                        let r = scale * (1.0 + (rnd() - 0.5) * 1e-15);
                        *q = [r * u.cos() * v.sin(), r * u.sin() * v.sin(), r * v.cos()];
                    }
                }
                // Four points near a plane.
                2 => {
                    for q in p.iter_mut().take(4) {
                        q[2] = scale * (0.5 + (rnd() - 0.5) * 1e-15);
                    }
                }
                _ => {}
            }
            let exact_o = robust::orient3d(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3]));
            assert_eq!(
                sgn(orient3d_filtered(&p[0], &p[1], &p[2], &p[3])),
                sgn(exact_o),
                "orient3d {p:?}"
            );
            let exact_i = robust::insphere(c3(&p[0]), c3(&p[1]), c3(&p[2]), c3(&p[3]), c3(&p[4]));
            assert_eq!(
                sgn(insphere_filtered(&p[0], &p[1], &p[2], &p[3], &p[4])),
                sgn(exact_i),
                "insphere {p:?}"
            );
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_insphere_is_bit_identical_to_scalar() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = comvs_core::testing::Rng::new(0x7777);
        let mut rnd = || rng.f64();
        for k in 0..200_000 {
            let scale = [1.0, 1e-30, 1e30, 1e-3][k % 4];
            let mut p: Vec<[f64; 3]> = (0..5)
                .map(|_| [rnd() * scale, rnd() * scale, rnd() * scale])
                .collect();
            if k % 2 == 1 {
                // Near-co-spherical: the filter fails and the exact predicate decides.
                for q in p.iter_mut() {
                    let (u, v) = (rnd() * std::f64::consts::TAU, rnd() * std::f64::consts::PI);
                    let r = scale * (1.0 + (rnd() - 0.5) * 1e-15);
                    *q = [r * u.cos() * v.sin(), r * u.sin() * v.sin(), r * v.cos()];
                }
            }
            let scalar = insphere_filtered(&p[0], &p[1], &p[2], &p[3], &p[4]);
            // SAFETY: AVX2 was detected above.
            let simd = unsafe { Avx2::insphere(&p[0], &p[1], &p[2], &p[3], &p[4]) };
            assert_eq!(scalar.to_bits(), simd.to_bits(), "{p:?}");
        }
    }
}
