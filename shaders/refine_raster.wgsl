// The refinement's depth rendering of a mesh in one view (ARCHITECTURE.md, "Mesh
// refinement"), one invocation per triangle. Pass DEPTH keeps the nearest depth per pixel
// (atomicMin on the bits of a positive f32, which order as the values do); pass FACE then
// writes, where a triangle's depth equals the kept one, the smallest such face index.
// Pixel centres, edges included, either winding, 1/z interpolated; triangles with a vertex
// nearer than `near` are skipped. CPU twin: worker/src/refine/raster.rs `rasterize` (f64).

#include "common/dispatch.wgsl"

const WORKGROUP: u32 = 64u;

// Mirrors `RasterParams` (worker/src/refine/gpu.rs).
struct RasterParams {
    // fx, fy, cx, cy.
    k: vec4<f32>,
    width: u32,
    height: u32,
    triangles: u32,
    pass_face: u32,
    near: f32,
    pad0: f32,
    pad1: f32,
    pad2: f32,
}

@group(0) @binding(0) var<uniform> params: RasterParams;
// Vertices in the camera frame (w unused).
@group(0) @binding(1) var<storage, read> vertices: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read> triangles: array<u32>;
// Per pixel: the nearest depth's bits (+inf where none) and the face (0xffffffff where none).
@group(0) @binding(3) var<storage, read_write> depth_bits: array<atomic<u32>>;
@group(0) @binding(4) var<storage, read_write> faces: array<atomic<u32>>;

fn edge(a: vec2<f32>, b: vec2<f32>, c: vec2<f32>) -> f32 {
    return (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
}

@compute @workgroup_size(64)
fn main(
    @builtin(workgroup_id) workgroup: vec3<u32>,
    @builtin(num_workgroups) num_workgroups: vec3<u32>,
    @builtin(local_invocation_index) local_index: u32,
) {
    let f = linear_index(workgroup, num_workgroups, local_index, WORKGROUP);
    if f >= params.triangles {
        return;
    }
    let p0 = vertices[triangles[3u * f]].xyz;
    let p1 = vertices[triangles[3u * f + 1u]].xyz;
    let p2 = vertices[triangles[3u * f + 2u]].xyz;
    if p0.z < params.near || p1.z < params.near || p2.z < params.near {
        return;
    }
    let k = params.k;
    let s0 = vec2<f32>(k.x * p0.x / p0.z + k.z, k.y * p0.y / p0.z + k.w);
    let s1 = vec2<f32>(k.x * p1.x / p1.z + k.z, k.y * p1.y / p1.z + k.w);
    let s2 = vec2<f32>(k.x * p2.x / p2.z + k.z, k.y * p2.y / p2.z + k.w);
    let area = edge(s0, s1, s2);
    if abs(area) < 1e-12 {
        return;
    }
    let lo = min(min(s0, s1), s2);
    let hi = max(max(s0, s1), s2);
    let x0 = u32(max(ceil(lo.x - 0.5), 0.0));
    let y0 = u32(max(ceil(lo.y - 0.5), 0.0));
    let x1 = u32(clamp(floor(hi.x - 0.5) + 1.0, 0.0, f32(params.width)));
    let y1 = u32(clamp(floor(hi.y - 0.5) + 1.0, 0.0, f32(params.height)));
    let inv_z = vec3<f32>(1.0 / p0.z, 1.0 / p1.z, 1.0 / p2.z);
    for (var y = y0; y < y1; y++) {
        for (var x = x0; x < x1; x++) {
            let c = vec2<f32>(f32(x) + 0.5, f32(y) + 0.5);
            let l = vec3<f32>(edge(s1, s2, c), edge(s2, s0, c), edge(s0, s1, c)) / area;
            if l.x < 0.0 || l.y < 0.0 || l.z < 0.0 {
                continue;
            }
            let z = 1.0 / dot(l, inv_z);
            let i = y * params.width + x;
            let bits = bitcast<u32>(z);
            if params.pass_face == 0u {
                atomicMin(&depth_bits[i], bits);
            } else if atomicLoad(&depth_bits[i]) == bits {
                atomicMin(&faces[i], f);
            }
        }
    }
}
