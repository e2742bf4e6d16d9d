//! The training views on the device: images uploaded once (RGBA8 words) with their L_dn edge
//! weights, the LLFF hold-out split, the scene extent and the background's first colour.

use comvs_core::scene::{Capture, ViewGeometry};

use super::losses::reference::edge_weights;
use super::train::TrainError;
use crate::gpu::{Gpu, GpuBuffer};

/// One view on the device.
pub struct TrainView {
    pub index: usize,
    pub name: String,
    pub geometry: ViewGeometry,
    pub rgb: GpuBuffer<u32>,
    pub edge_weights: GpuBuffer<f32>,
    /// The same pixels on the host, in [0, 1] (held-out scoring reads them).
    pub target: Vec<f64>,
}

/// Loads every view of `capture` at `max_size` onto the device.
pub fn upload_views(
    gpu: &Gpu,
    capture: &Capture,
    max_size: u32,
) -> Result<Vec<TrainView>, TrainError> {
    let mut views = Vec::with_capacity(capture.images.len());
    for i in 0..capture.images.len() {
        let v = capture.load_view(i, max_size)?;
        let (w, h) = (v.geometry.width as usize, v.geometry.height as usize);
        let words: Vec<u32> = v
            .rgb
            .chunks_exact(3)
            .map(|p| u32::from_le_bytes([p[0], p[1], p[2], 255]))
            .collect();
        let target: Vec<f64> = v.rgb.iter().map(|&c| c as f64 / 255.0).collect();
        let weights: Vec<f32> = edge_weights(&target, w, h)
            .into_iter()
            .map(|x| x as f32)
            .collect();
        views.push(TrainView {
            index: i,
            name: v.name.clone(),
            geometry: v.geometry,
            rgb: gpu.upload("train view rgba8", &words)?,
            edge_weights: gpu.upload("train view edge weights", &weights)?,
            target,
        });
    }
    Ok(views)
}

/// The LLFF split as 3DGS, PGSR and gsplat make it: the views sorted by image name, and
/// every `every`-th of that order (0, every, 2·every, …) held out, so a capture's held-out
/// set is the one those tools score whatever order its model file lists the images in. With
/// one view or `every` = 0 none is. Indexed like `names`.
pub fn held_out<S: AsRef<str>>(names: &[S], every: u32) -> Vec<bool> {
    let mut order: Vec<usize> = (0..names.len()).collect();
    order.sort_by(|&a, &b| names[a].as_ref().cmp(names[b].as_ref()).then(a.cmp(&b)));
    let mut test = vec![false; names.len()];
    if every > 0 && names.len() > 1 {
        for (rank, &i) in order.iter().enumerate() {
            test[i] = rank % every as usize == 0;
        }
    }
    test
}

/// The scene extent 3DGS scales the position learning rate and the densification scales by:
/// 1.1 × the largest distance of a camera centre from their mean.
pub fn scene_extent(views: &[ViewGeometry]) -> f32 {
    let n = views.len().max(1) as f64;
    let mut mean = [0.0; 3];
    for v in views {
        let c = v.centre();
        for a in 0..3 {
            mean[a] += c[a] / n;
        }
    }
    let r = views
        .iter()
        .map(|v| comvs_core::geometry::distance(v.centre(), mean))
        .fold(0.0f64, f64::max);
    (1.1 * r.max(1e-6)) as f32
}

/// The mean colour of the training images' border pixels: where the background shows most.
pub(super) fn border_colour(views: &[TrainView], train: &[usize]) -> [f32; 3] {
    let mut sum = [0.0f64; 3];
    let mut n = 0usize;
    for &i in train {
        let v = &views[i];
        let (w, h) = (v.geometry.width as usize, v.geometry.height as usize);
        for y in 0..h {
            for x in 0..w {
                if x == 0 || y == 0 || x + 1 == w || y + 1 == h {
                    for c in 0..3 {
                        sum[c] += v.target[(y * w + x) * 3 + c];
                    }
                    n += 1;
                }
            }
        }
    }
    sum.map(|s| (s / n.max(1) as f64) as f32)
}

#[cfg(test)]
mod tests {
    use super::held_out;

    #[test]
    fn held_out_follows_the_names_not_the_file_order() {
        // A model file that lists the images out of name order (COLMAP writes them in the
        // order it registered them).
        let names = [
            "0012.png", "0000.png", "0003.png", "0008.png", "0001.png", "0016.png", "0020.png",
            "0002.png", "0005.png",
        ];
        let test = held_out(&names, 8);
        let held: Vec<&str> = (0..names.len())
            .filter(|&i| test[i])
            .map(|i| names[i])
            .collect();
        assert_eq!(held, ["0000.png", "0020.png"]);
        // Every 2nd of 0000 0001 0002 0003 0005 0008 0012 0016 0020.
        let test = held_out(&names, 2);
        let mut held: Vec<&str> = (0..names.len())
            .filter(|&i| test[i])
            .map(|i| names[i])
            .collect();
        held.sort();
        assert_eq!(
            held,
            ["0000.png", "0002.png", "0005.png", "0012.png", "0020.png"]
        );
        assert!(held_out(&["a.png"], 8).iter().all(|&t| !t));
        assert!(held_out(&names, 0).iter().all(|&t| !t));
        assert!(held_out(&names, 1).iter().all(|&t| t));
    }
}
