// The geometry of one Gaussian in one view, shared by the projection and its backward pass.
#include "common/splat.wgsl"

// Per-Gaussian parameter record: mean (3), rotation quaternion w x y z (4), log-scale (3),
// opacity logit (1), then sh_coeffs RGB triples (coefficient-major).
const SH_OFFSET: u32 = 11u;

fn gaussian_stride(sh_coeffs: u32) -> u32 {
    return SH_OFFSET + 3u * sh_coeffs;
}

struct Gaussian {
    mean: vec3<f32>,
    rotation: vec4<f32>,
    log_scale: vec3<f32>,
    opacity_logit: f32,
}

struct Projection {
    visible: bool,
    mean_cam: vec3<f32>,
    mean2d: vec2<f32>,
    // Screen covariance after the low-pass (xx, xy, yy) and its inverse (a, b, c).
    cov2d: vec3<f32>,
    conic: vec3<f32>,
    opacity: f32,
    // Shortest axis in the camera frame, flipped to face the camera, and -N.mean_cam >= 0.
    normal: vec3<f32>,
    distance: f32,
    // Intermediates the backward pass reuses.
    rot: mat3x3<f32>,
    scale: vec3<f32>,
    q_norm: f32,
    jt: mat3x2<f32>,
    sigma: mat3x3<f32>,
    t_ratio: vec2<f32>,
    t_clamped: vec2<f32>,
    axis: u32,
    flip: f32,
}

// Index of the shortest axis (first on ties; the CPU reference uses the same rule).
fn shortest_axis(s: vec3<f32>) -> u32 {
    var k = 0u;
    if s.y < s.x {
        k = 1u;
    }
    if s.z < s[k] {
        k = 2u;
    }
    return k;
}

fn project_gaussian(g: Gaussian, p: SplatParams) -> Projection {
    var out: Projection;
    out.visible = false;
    if !finite3(g.mean) || !finite3(g.log_scale) || !finite3(g.rotation.xyz)
        || !is_finite(g.rotation.w) || !is_finite(g.opacity_logit) {
        return out;
    }
    let q_norm = length(g.rotation);
    if !(q_norm > 1e-12) || !is_finite(q_norm) {
        return out;
    }
    let rot = quat_to_mat(g.rotation / q_norm);
    let scale = exp(g.log_scale);
    let w = world_to_camera(p);
    let t = vec3<f32>(p.w2c0.w, p.w2c1.w, p.w2c2.w);
    let mc = w * g.mean + t;
    if !(mc.z >= p.near) || !finite3(scale) {
        return out;
    }
    let m = mat3x3<f32>(rot[0] * scale.x, rot[1] * scale.y, rot[2] * scale.z);
    let sigma = m * transpose(m);
    // EWA: J is the Jacobian of the perspective projection at the mean, with x/z and y/z
    // clamped to 1.3x the image (3DGS) so huge off-screen splats stay bounded.
    let ratio = mc.xy / mc.z;
    let tc = vec2<f32>(clamp(ratio.x, p.limits.x, p.limits.y), clamp(ratio.y, p.limits.z, p.limits.w));
    let fx = p.k.x;
    let fy = p.k.y;
    let j = mat3x2<f32>(
        vec2<f32>(fx / mc.z, 0.0),
        vec2<f32>(0.0, fy / mc.z),
        vec2<f32>(-fx * tc.x / mc.z, -fy * tc.y / mc.z),
    );
    let jt = j * w;
    let cov = jt * sigma * transpose(jt);
    let cxx = cov[0][0] + p.low_pass;
    let cxy = cov[0][1];
    let cyy = cov[1][1] + p.low_pass;
    let det = cxx * cyy - cxy * cxy;
    if !(det > 0.0) || !is_finite(det) {
        return out;
    }
    let opacity = sigmoid(g.opacity_logit);
    if !(opacity >= p.alpha_threshold) {
        return out;
    }
    out.mean_cam = mc;
    out.mean2d = vec2<f32>(fx * ratio.x + p.k.z, fy * ratio.y + p.k.w);
    out.cov2d = vec3<f32>(cxx, cxy, cyy);
    out.conic = vec3<f32>(cyy, -cxy, cxx) / det;
    out.opacity = opacity;
    let axis = shortest_axis(scale);
    var n = w * rot[axis];
    var flip = 1.0;
    if dot(n, mc) > 0.0 {
        flip = -1.0;
    }
    n = n * flip;
    out.normal = n;
    out.distance = -dot(n, mc);
    out.rot = rot;
    out.scale = scale;
    out.q_norm = q_norm;
    out.jt = jt;
    out.sigma = sigma;
    out.t_ratio = ratio;
    out.t_clamped = tc;
    out.axis = axis;
    out.flip = flip;
    out.visible = finite3(mc) && is_finite(out.mean2d.x) && is_finite(out.mean2d.y);
    return out;
}
