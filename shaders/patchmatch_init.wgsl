// PatchMatch initialisation: pixels without a valid plane (depth ≤ 0 or NaN, e.g. a cold start
// or invalid seed pixels) get a random one; every pixel's cost is (re)computed.
#include "common/patchmatch.wgsl"

@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) id: vec3<u32>) {
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    let i = id.y * params.width + id.x;
    var plane = planes[i];
    let r = ref_ray(vec2<f32>(f32(id.x) + 0.5, f32(id.y) + 0.5));
    let valid = plane.w > 0.0 && plane.w < 3.0e38 && abs(dot(plane.xyz, plane.xyz) - 1.0) < 1e-3;
    if !valid {
        let n = random_normal(random01(id.x, id.y, 0u), random01(id.x, id.y, 1u), r);
        plane = vec4<f32>(n, random_depth(random01(id.x, id.y, 2u)));
    } else if dot(plane.xyz, r) > 0.0 {
        plane = vec4<f32>(-plane.xyz, plane.w);
    }
    planes[i] = plane;
    load_ref_window(i32(id.x), i32(id.y));
    costs[i] = hypothesis_cost(i32(id.x), i32(id.y), plane.xyz, plane.w);
}
