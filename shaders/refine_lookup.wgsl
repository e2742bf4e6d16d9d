// The refinement's per-pixel lookup (ARCHITECTURE.md, "Mesh refinement"): each reference
// pixel that sees a face is lifted onto the face's plane and looked up in the source view.
// Writes per pixel (valid, I_ij, ∂I_ij/∂z, z) and the point's barycentric coordinates.
// CPU twin: worker/src/refine/photo.rs `lookup` (the same steps in f64).

const WORKGROUP_X: u32 = 8u;
const WORKGROUP_Y: u32 = 8u;
const NO_FACE: u32 = 0xffffffffu;

// Mirrors `LookupParams` (worker/src/refine/gpu.rs).
struct LookupParams {
    // fx, fy, cx, cy.
    reference_k: vec4<f32>,
    source_k: vec4<f32>,
    // Rows of R = R_source · R_referenceᵀ, w: t = t_source − R · t_reference (reference
    // camera frame → source camera frame).
    r0: vec4<f32>,
    r1: vec4<f32>,
    r2: vec4<f32>,
    reference_width: u32,
    reference_height: u32,
    source_width: u32,
    source_height: u32,
    occlusion_tolerance: f32,
    near: f32,
    pad0: f32,
    pad1: f32,
}

@group(0) @binding(0) var<uniform> params: LookupParams;
// The reference view's rendering: face per pixel.
@group(0) @binding(1) var<storage, read> faces: array<u32>;
// Vertices in the reference camera frame (w unused).
@group(0) @binding(2) var<storage, read> vertices: array<vec4<f32>>;
// Three vertex indices per face.
@group(0) @binding(3) var<storage, read> triangles: array<u32>;
@group(0) @binding(4) var<storage, read> source_depth: array<f32>;
@group(0) @binding(5) var<storage, read> source_grey: array<f32>;
// Two per pixel: (valid, I_ij, ∂I_ij/∂z, z) and (b0, b1, b2, 0).
@group(0) @binding(6) var<storage, read_write> lookups: array<vec4<f32>>;

fn grey_at(x: u32, y: u32) -> f32 {
    return source_grey[y * params.source_width + x];
}

@compute @workgroup_size(8, 8)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.reference_width || id.y >= params.reference_height {
        return;
    }
    let i = id.y * params.reference_width + id.x;
    lookups[2u * i] = vec4<f32>(0.0);
    lookups[2u * i + 1u] = vec4<f32>(0.0);
    let f = faces[i];
    if f == NO_FACE {
        return;
    }
    let k = params.reference_k;
    let d = vec3<f32>(
        (f32(id.x) + 0.5 - k.z) / k.x,
        (f32(id.y) + 0.5 - k.w) / k.y,
        1.0,
    );
    let p0 = vertices[triangles[3u * f]].xyz;
    let p1 = vertices[triangles[3u * f + 1u]].xyz;
    let p2 = vertices[triangles[3u * f + 2u]].xyz;
    let e1 = p1 - p0;
    let e2 = p2 - p0;
    let n = cross(e1, e2);
    let nd = dot(n, d);
    if nd == 0.0 {
        return;
    }
    let z = dot(n, p0) / nd;
    if z < params.near {
        return;
    }
    let x = d * z;
    let nn = dot(n, n);
    let b1 = dot(cross(x - p0, e2), n) / nn;
    let b2 = dot(cross(e1, x - p0), n) / nn;
    let q = vec3<f32>(
        dot(params.r0.xyz, x) + params.r0.w,
        dot(params.r1.xyz, x) + params.r1.w,
        dot(params.r2.xyz, x) + params.r2.w,
    );
    if q.z < params.near {
        return;
    }
    let s = params.source_k;
    let u = s.x * q.x / q.z + s.z;
    let v = s.y * q.y / q.z + s.w;
    let sw = f32(params.source_width);
    let sh = f32(params.source_height);
    if !(u >= 0.5 && v >= 0.5 && u <= sw - 0.5 && v <= sh - 0.5) {
        return;
    }
    let px = min(u32(u), params.source_width - 1u);
    let py = min(u32(v), params.source_height - 1u);
    let seen = source_depth[py * params.source_width + px];
    if seen <= 0.0 || abs(q.z - seen) > params.occlusion_tolerance * seen {
        return;
    }
    // Bilinear sample at pixel-index coordinates and its derivatives.
    let fx = u - 0.5;
    let fy = v - 0.5;
    let x0 = min(u32(floor(fx)), params.source_width - 2u);
    let y0 = min(u32(floor(fy)), params.source_height - 2u);
    let ax = fx - f32(x0);
    let ay = fy - f32(y0);
    let i00 = grey_at(x0, y0);
    let i10 = grey_at(x0 + 1u, y0);
    let i01 = grey_at(x0, y0 + 1u);
    let i11 = grey_at(x0 + 1u, y0 + 1u);
    let value = (1.0 - ay) * ((1.0 - ax) * i00 + ax * i10) + ay * ((1.0 - ax) * i01 + ax * i11);
    let gu = (1.0 - ay) * (i10 - i00) + ay * (i11 - i01);
    let gv = (1.0 - ax) * (i01 - i00) + ax * (i11 - i10);
    // ∂q/∂z = R d, then the projection's Jacobian.
    let dq = vec3<f32>(dot(params.r0.xyz, d), dot(params.r1.xyz, d), dot(params.r2.xyz, d));
    let du = s.x * (dq.x * q.z - q.x * dq.z) / (q.z * q.z);
    let dv = s.y * (dq.y * q.z - q.y * dq.z) / (q.z * q.z);
    lookups[2u * i] = vec4<f32>(1.0, value, gu * du + gv * dv, z);
    lookups[2u * i + 1u] = vec4<f32>(1.0 - b1 - b2, b1, b2, 0.0);
}
