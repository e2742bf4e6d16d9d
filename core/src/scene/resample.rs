//! Shrinking 8-bit images with a box filter.
//!
//! A shrunk view is the target the Gaussians learn to reproduce and the image PatchMatch
//! matches, so its filter decides what "the image at the training size" means. The box
//! filter here is the convolution resampler's box in Pillow's convention (`Image.BOX`), the
//! one the benchmarks' ground truth at render size is made with: output pixel `o` averages
//! the source pixels whose centres lie in its footprint `(o·s, (o+1)·s]` (s = in / out), each
//! with weight 1. At an integer ratio that is the exact block mean. The triangle filter we
//! used before reaches twice as far and blurs: at 512 → 320 px its images differ from the
//! box-filtered ones by 0.02 SSIM, which the trained model then reproduced.
//!
//! Separable, horizontal pass first, with the intermediate rounded to 8 bits, as Pillow does.

/// The source range and weights of each output pixel along one axis.
struct Taps {
    start: Vec<usize>,
    weights: Vec<Vec<f64>>,
}

fn box_taps(n_in: usize, n_out: usize) -> Taps {
    let scale = n_in as f64 / n_out as f64;
    let filter_scale = scale.max(1.0);
    let support = 0.5 * filter_scale;
    let mut start = Vec::with_capacity(n_out);
    let mut weights = Vec::with_capacity(n_out);
    for o in 0..n_out {
        let centre = (o as f64 + 0.5) * scale;
        let lo = ((centre - support + 0.5).floor().max(0.0)) as usize;
        let hi = ((centre + support + 0.5).floor() as usize).min(n_in);
        // The box at the source pixel centres, relative to the footprint's centre.
        let mut w: Vec<f64> = (lo..hi)
            .map(|i| {
                let t = (i as f64 - centre + 0.5) * (1.0 / filter_scale);
                if t > -0.5 && t <= 0.5 { 1.0 } else { 0.0 }
            })
            .collect();
        let sum: f64 = w.iter().sum();
        if sum > 0.0 {
            w.iter_mut().for_each(|v| *v /= sum);
        }
        start.push(lo);
        weights.push(w);
    }
    Taps { start, weights }
}

fn round8(v: f64) -> u8 {
    (v + 0.5).floor().clamp(0.0, 255.0) as u8
}

/// Resizes a row-major 8-bit image with `channels` interleaved channels from `w × h` to
/// `out_w × out_h` with the box filter. Meant for shrinking (each output pixel then covers
/// at least one source pixel centre); for enlarging it picks the nearest pixel.
pub fn box_resize(
    src: &[u8],
    (w, h): (u32, u32),
    channels: usize,
    (out_w, out_h): (u32, u32),
) -> Vec<u8> {
    let (w, h, ow, oh) = (w as usize, h as usize, out_w as usize, out_h as usize);
    assert_eq!(src.len(), w * h * channels, "box_resize: buffer size");
    // Rows first (h lines of w → ow), then columns (ow lines of h → oh).
    let mut mid = vec![0u8; ow * h * channels];
    box_pass(
        src,
        &mut mid,
        channels,
        &box_taps(w, ow),
        h,
        |y, x| y * w + x,
        |y, o| y * ow + o,
    );
    let mut out = vec![0u8; ow * oh * channels];
    box_pass(
        &mid,
        &mut out,
        channels,
        &box_taps(h, oh),
        ow,
        |x, y| y * ow + x,
        |x, o| o * ow + x,
    );
    out
}

/// One separable pass over `lines` lines: output sample `o` of line `l` (pixel
/// `to(l, o)` of `dst`) is the weighted sum of its taps, source pixels `from(l, i)`.
fn box_pass(
    src: &[u8],
    dst: &mut [u8],
    channels: usize,
    taps: &Taps,
    lines: usize,
    from: impl Fn(usize, usize) -> usize,
    to: impl Fn(usize, usize) -> usize,
) {
    for l in 0..lines {
        for (o, (&start, weights)) in taps.start.iter().zip(&taps.weights).enumerate() {
            for c in 0..channels {
                let s: f64 = weights
                    .iter()
                    .enumerate()
                    .map(|(k, wt)| wt * src[from(l, start + k) * channels + c] as f64)
                    .sum();
                dst[to(l, o) * channels + c] = round8(s);
            }
        }
    }
}

/// Resizes an image to `(w, h)`: the box filter when shrinking, the triangle filter when a
/// side grows. What loading a view and `fit-image` use.
pub fn shrink<P: image::Pixel<Subpixel = u8> + 'static>(
    im: &image::ImageBuffer<P, Vec<u8>>,
    (w, h): (u32, u32),
) -> image::ImageBuffer<P, Vec<u8>> {
    if w > im.width() || h > im.height() {
        return image::imageops::resize(im, w, h, image::imageops::FilterType::Triangle);
    }
    let out = box_resize(
        im.as_raw(),
        im.dimensions(),
        P::CHANNEL_COUNT as usize,
        (w, h),
    );
    image::ImageBuffer::from_raw(w, h, out).expect("box_resize returns w * h pixels")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_image(w: usize, h: usize, channels: usize, seed: u64) -> Vec<u8> {
        let mut s = seed;
        (0..w * h * channels)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (s >> 56) as u8
            })
            .collect()
    }

    #[test]
    fn an_integer_ratio_gives_the_block_mean() {
        for (w, h, f, ch) in [(8, 6, 2, 3), (9, 12, 3, 1), (4, 4, 4, 3), (5, 3, 1, 3)] {
            let src = random_image(w, h, ch, (w * h) as u64);
            let out = box_resize(
                &src,
                (w as u32, h as u32),
                ch,
                ((w / f) as u32, (h / f) as u32),
            );
            for oy in 0..h / f {
                for ox in 0..w / f {
                    for c in 0..ch {
                        // Row means first (rounded), then their mean: the two passes.
                        let rows: Vec<u8> = (0..f)
                            .map(|dy| {
                                let s: u32 = (0..f)
                                    .map(|dx| {
                                        src[((oy * f + dy) * w + ox * f + dx) * ch + c] as u32
                                    })
                                    .sum();
                                round8(s as f64 / f as f64)
                            })
                            .collect();
                        let mean = rows.iter().map(|&v| v as f64).sum::<f64>() / f as f64;
                        assert_eq!(out[((oy * (w / f)) + ox) * ch + c], round8(mean));
                    }
                }
            }
        }
    }

    #[test]
    fn each_output_averages_the_source_centres_in_its_footprint() {
        // Brute force over the definition, one row at a time (h = 1 skips the vertical pass's
        // effect), for non-integer ratios and odd sizes.
        for (w, ow) in [(512, 320), (7, 3), (10, 4), (13, 13), (5, 1)] {
            let src = random_image(w, 1, 1, w as u64);
            let out = box_resize(&src, (w as u32, 1), 1, (ow as u32, 1));
            let s = w as f64 / ow as f64;
            assert_eq!(out.len(), ow);
            for (o, &got) in out.iter().enumerate() {
                let inside: Vec<f64> = (0..w)
                    .filter(|&i| {
                        let c = i as f64 + 0.5;
                        c > o as f64 * s && c <= (o + 1) as f64 * s
                    })
                    .map(|i| src[i] as f64)
                    .collect();
                assert!(
                    !inside.is_empty(),
                    "{w} -> {ow}: pixel {o} covers no centre"
                );
                let mean = inside.iter().sum::<f64>() / inside.len() as f64;
                assert_eq!(got, round8(mean), "{w} -> {ow}: pixel {o}");
            }
        }
    }

    #[test]
    fn a_constant_image_stays_constant() {
        let src = vec![77u8; 31 * 17 * 3];
        let out = box_resize(&src, (31, 17), 3, (11, 6));
        assert_eq!(out.len(), 11 * 6 * 3);
        assert!(out.iter().all(|&v| v == 77));
    }
}
