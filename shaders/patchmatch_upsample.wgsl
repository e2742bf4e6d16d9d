// Coarse-to-fine: each fine pixel takes the plane of the coarse pixel covering it, with the
// depth transferred along the plane to its own ray (normals keep; ρ is scale-free because rays
// are in normalised camera coordinates). Costs are recomputed by patchmatch_init afterwards.

// Mirrors gpu struct `UpsampleParams`.
struct UpsampleParams {
    width: u32,
    height: u32,
    coarse_width: u32,
    coarse_height: u32,
    k: vec4<f32>,
    coarse_k: vec4<f32>,
}

@group(0) @binding(0) var<uniform> up: UpsampleParams;
@group(0) @binding(1) var<storage, read> coarse: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> fine: array<vec4<f32>>;

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= up.width || id.y >= up.height {
        return;
    }
    let cx = min(id.x / 2u, up.coarse_width - 1u);
    let cy = min(id.y / 2u, up.coarse_height - 1u);
    let p = coarse[cy * up.coarse_width + cx];
    let rc = vec3<f32>((f32(cx) + 0.5 - up.coarse_k.z) / up.coarse_k.x, (f32(cy) + 0.5 - up.coarse_k.w) / up.coarse_k.y, 1.0);
    let rf = vec3<f32>((f32(id.x) + 0.5 - up.k.z) / up.k.x, (f32(id.y) + 0.5 - up.k.w) / up.k.y, 1.0);
    let nf = dot(p.xyz, rf);
    var d = -1.0;
    if p.w > 0.0 && abs(nf) > 1e-8 {
        d = p.w * dot(p.xyz, rc) / nf;
    }
    fine[id.y * up.width + id.x] = vec4<f32>(p.xyz, select(-1.0, d, d > 0.0));
}
