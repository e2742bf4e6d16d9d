// The bindings every per-Gaussian kernel shares (splat_project and splat_project_backward)
// and the reader of one Gaussian's record over them; the geometry itself stays binding-free
// in common/splat_gaussian.wgsl. `gaussians` holds the records of `window` only.
#include "common/splat_gaussian.wgsl"
#include "common/window.wgsl"

@group(0) @binding(0) var<uniform> params: SplatParams;
@group(0) @binding(1) var<storage, read> gaussians: array<f32>;
@group(0) @binding(2) var<uniform> window: RecordWindow;

// The geometry of the window's local record j (Gaussian window.first + j).
fn load_gaussian(j: u32) -> Gaussian {
    let b = j * gaussian_stride(params.sh_coeffs);
    var g: Gaussian;
    g.mean = vec3<f32>(gaussians[b], gaussians[b + 1u], gaussians[b + 2u]);
    g.rotation = vec4<f32>(gaussians[b + 3u], gaussians[b + 4u], gaussians[b + 5u], gaussians[b + 6u]);
    g.log_scale = vec3<f32>(gaussians[b + 7u], gaussians[b + 8u], gaussians[b + 9u]);
    g.opacity_logit = gaussians[b + 10u];
    return g;
}
