//! Loading a view's pixels: decode, undistort to pinhole, shrink to `max_size` (box filter).
//!
//! Undistortion keeps the camera's focal lengths, principal point and image size and remaps
//! each output pixel centre through the distortion model (COLMAP's forward model, so no
//! iterative inversion is needed) with bilinear sampling. Pixels whose source falls outside the
//! image are black and masked out.

use std::path::PathBuf;

use image::{GrayImage, RgbImage};

use super::camera::Distortion;
use super::capture::{Capture, ViewGeometry};
use super::resample::shrink;

#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error("{}: cannot decode image: {source}", path.display())]
    Decode {
        path: PathBuf,
        #[source]
        source: image::ImageError,
    },
}

/// One view ready for the pipeline: RGB8 pixels, optional mask, pinhole geometry.
#[derive(Debug, Clone)]
pub struct ViewImage {
    pub index: usize,
    pub name: String,
    pub geometry: ViewGeometry,
    /// Row-major RGB8, `width * height * 3` bytes.
    pub rgb: Vec<u8>,
    /// Row-major, 255 = use the pixel; `None` when every pixel is valid.
    pub mask: Option<Vec<u8>>,
}

impl Capture {
    /// Decodes and prepares image `index` for processing at `max_size`.
    pub fn load_view(&self, index: usize, max_size: u32) -> Result<ViewImage, LoadError> {
        let im = &self.images[index];
        let decode = |path: &PathBuf| {
            image::ImageReader::open(path)
                .map_err(image::ImageError::IoError)
                .and_then(|r| r.with_guessed_format().map_err(image::ImageError::IoError))
                .and_then(|r| r.decode())
                .map_err(|source| LoadError::Decode {
                    path: path.clone(),
                    source,
                })
        };
        let mut rgb = decode(&im.path)?.to_rgb8();
        let mut mask = match &im.mask_path {
            Some(p) => Some(decode(p)?.to_luma8()),
            None => None,
        };
        let distortion = self.distortion_of(index);
        if !distortion.is_none() {
            let (k, _) = self.camera_of(index).intrinsics();
            let (out, valid) = undistort(&rgb, mask.as_ref(), &k, &distortion);
            rgb = out;
            mask = Some(valid);
        }
        let geometry = self.view_geometry(index, max_size);
        let size = (geometry.width, geometry.height);
        if size != rgb.dimensions() {
            rgb = shrink(&rgb, size);
            mask = mask.map(|m| {
                let mut r = shrink(&m, size);
                r.pixels_mut()
                    .for_each(|p| p.0[0] = if p.0[0] >= 128 { 255 } else { 0 });
                r
            });
        }
        Ok(ViewImage {
            index,
            name: im.name.clone(),
            geometry,
            rgb: rgb.into_raw(),
            mask: mask.map(GrayImage::into_raw),
        })
    }
}

/// Remaps a distorted image to the undistorted pinhole camera with the same intrinsics.
/// Returns the image and a validity mask (combined with `mask` when given).
fn undistort(
    src: &RgbImage,
    mask: Option<&GrayImage>,
    k: &super::camera::Intrinsics,
    d: &Distortion,
) -> (RgbImage, GrayImage) {
    let (w, h) = src.dimensions();
    let mut out = RgbImage::new(w, h);
    let mut valid = GrayImage::new(w, h);
    for v in 0..h {
        for u in 0..w {
            let x = (u as f64 + 0.5 - k.cx) / k.fx;
            let y = (v as f64 + 0.5 - k.cy) / k.fy;
            let (xd, yd) = d.apply(x, y);
            // Continuous source coordinates → index coordinates of pixel centres.
            let sx = k.fx * xd + k.cx - 0.5;
            let sy = k.fy * yd + k.cy - 0.5;
            if sx < 0.0 || sy < 0.0 || sx > (w - 1) as f64 || sy > (h - 1) as f64 {
                continue;
            }
            let (x0, y0) = (sx.floor() as u32, sy.floor() as u32);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (sx - x0 as f64, sy - y0 as f64);
            let lerp = |get: &dyn Fn(u32, u32) -> f64| {
                let top = get(x0, y0) * (1.0 - fx) + get(x1, y0) * fx;
                let bottom = get(x0, y1) * (1.0 - fx) + get(x1, y1) * fx;
                top * (1.0 - fy) + bottom * fy
            };
            let px = [0, 1, 2].map(|c| lerp(&|x, y| src.get_pixel(x, y).0[c] as f64).round() as u8);
            out.put_pixel(u, v, image::Rgb(px));
            let keep = mask.is_none_or(|m| lerp(&|x, y| m.get_pixel(x, y).0[0] as f64) >= 128.0);
            valid.put_pixel(u, v, image::Luma([if keep { 255 } else { 0 }]));
        }
    }
    (out, valid)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::camera::Intrinsics;

    #[test]
    fn undistort_inverts_a_synthetic_distortion() {
        // Paint a pinhole image of a smooth pattern, distort it with the forward model, and check
        // that undistortion gives the pinhole image back.
        let (w, h) = (96u32, 64u32);
        let k = Intrinsics {
            fx: 80.0,
            fy: 80.0,
            cx: 48.0,
            cy: 32.0,
        };
        // OPENCV, FULL_OPENCV with k3 and the rational terms, and an equidistant fisheye.
        let brown = Distortion {
            k1: -0.08,
            k2: 0.01,
            p1: 0.002,
            p2: -0.001,
            ..Distortion::NONE
        };
        let full = Distortion {
            k3: 0.02,
            k4: 0.01,
            k5: -0.002,
            ..brown
        };
        let fisheye = Distortion {
            k1: 0.03,
            k2: -0.01,
            k3: 0.002,
            fisheye: true,
            ..Distortion::NONE
        };
        for d in [brown, full, fisheye] {
            check_undistortion(w, h, k, d);
        }
    }

    fn check_undistortion(w: u32, h: u32, k: Intrinsics, d: Distortion) {
        let pattern = |x: f64, y: f64| (127.0 + 100.0 * (x * 6.0).sin() * (y * 5.0).cos()) as u8;
        let truth = RgbImage::from_fn(w, h, |u, v| {
            let x = (u as f64 + 0.5 - k.cx) / k.fx;
            let y = (v as f64 + 0.5 - k.cy) / k.fy;
            image::Rgb([pattern(x, y); 3])
        });
        // The distorted image: pixel (u, v) shows the undistorted point whose distortion lands
        // there. Invert the forward model by fixed-point iteration to build it.
        let distorted = RgbImage::from_fn(w, h, |u, v| {
            let xd = (u as f64 + 0.5 - k.cx) / k.fx;
            let yd = (v as f64 + 0.5 - k.cy) / k.fy;
            let (mut x, mut y) = (xd, yd);
            for _ in 0..50 {
                let (ax, ay) = d.apply(x, y);
                x += xd - ax;
                y += yd - ay;
            }
            image::Rgb([pattern(x, y); 3])
        });
        let (out, valid) = undistort(&distorted, None, &k, &d);
        let mut err = 0.0;
        let mut n = 0;
        for v in 4..h - 4 {
            for u in 4..w - 4 {
                if valid.get_pixel(u, v).0[0] == 255 {
                    err +=
                        (out.get_pixel(u, v).0[0] as f64 - truth.get_pixel(u, v).0[0] as f64).abs();
                    n += 1;
                }
            }
        }
        assert!(n > 3500, "{d:?}: most pixels stay valid ({n})");
        assert!(
            err / (n as f64) < 3.0,
            "{d:?}: mean abs error {}",
            err / n as f64
        );
    }
}
