// One red–black half-iteration of PatchMatch: pixels of `params.colour` take the best of
// their current plane, the best plane of each of 8 neighbourhood regions (transferred by the
// plane-induced depth), and random perturbations whose size shrinks with the iteration.
// Regions (ACMH-style, all at odd offsets so they hold the other colour): 4 near V-shapes of
// 5 samples and 4 far strips of 11 samples (distance 3 … 23) up, down, left and right.
#include "common/patchmatch.wgsl"

fn neighbour_plane(x: i32, y: i32, ox: i32, oy: i32, best: ptr<function, f32>, found: ptr<function, vec4<f32>>, at: ptr<function, vec2<i32>>) {
    let qx = x + ox;
    let qy = y + oy;
    if qx < 0 || qy < 0 || qx >= i32(params.width) || qy >= i32(params.height) {
        return;
    }
    let j = u32(qy) * params.width + u32(qx);
    let c = costs[j];
    if c < *best {
        *best = c;
        *found = planes[j];
        *at = vec2<i32>(qx, qy);
    }
}

// Offsets of region `r` (0–3 near V-shapes, 4–7 far strips) rotated to direction r % 4.
fn region_offset(r: u32, k: i32) -> vec2<i32> {
    var o: vec2<i32>;
    if r < 4u {
        // V-shape opening away from the pixel: (0,-1) (-1,-2) (1,-2) (-2,-3) (2,-3).
        var table = array<vec2<i32>, 5>(vec2<i32>(0, -1), vec2<i32>(-1, -2), vec2<i32>(1, -2), vec2<i32>(-2, -3), vec2<i32>(2, -3));
        o = table[k];
    } else {
        o = vec2<i32>(0, -(3 + 2 * k));
    }
    switch r % 4u {
        case 0u: { return o; }
        case 1u: { return vec2<i32>(-o.x, -o.y); }
        case 2u: { return vec2<i32>(o.y, o.x); }
        default: { return vec2<i32>(-o.y, -o.x); }
    }
}

// Depth at pixel centre px of the plane `plane` hypothesised at pixel centre q.
fn transfer_depth(plane: vec4<f32>, q: vec2<i32>, px: vec2<f32>) -> f32 {
    let rq = ref_ray(vec2<f32>(f32(q.x) + 0.5, f32(q.y) + 0.5));
    let rho = plane.w * dot(plane.xyz, rq);
    let np = dot(plane.xyz, ref_ray(px));
    if abs(np) < 1e-8 {
        return -1.0;
    }
    return rho / np;
}

// Launched over (ceil(width / 2), height): invocation (t, y) is pixel x = 2t + ((y + colour) & 1),
// so every lane works on a pixel of this colour (no half-idle SIMD groups).
@compute @workgroup_size(16, 16)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let id = vec2<u32>(2u * gid.x + ((gid.y + params.colour) & 1u), gid.y);
    if id.x >= params.width || id.y >= params.height {
        return;
    }
    let x = i32(id.x);
    let y = i32(id.y);
    let i = id.y * params.width + id.x;
    let px = vec2<f32>(f32(x) + 0.5, f32(y) + 0.5);
    let r = ref_ray(px);
    var plane = planes[i];
    var cost = costs[i];
    load_ref_window(x, y);

    // Propagation.
    for (var region = 0u; region < 8u; region++) {
        var best = 3.0e38;
        var found = vec4<f32>(0.0);
        var at = vec2<i32>(-1, -1);
        let samples = select(11, 5, region < 4u);
        for (var k = 0; k < samples; k++) {
            let o = region_offset(region, k);
            neighbour_plane(x, y, o.x, o.y, &best, &found, &at);
        }
        if at.x < 0 {
            continue;
        }
        let d = transfer_depth(found, at, px);
        if !(d >= params.depth_min && d <= params.depth_max) {
            continue;
        }
        let n = select(found.xyz, -found.xyz, dot(found.xyz, r) > 0.0);
        let c = hypothesis_cost(x, y, n, d);
        if c < cost {
            cost = c;
            plane = vec4<f32>(n, d);
        }
    }

    // Random refinement: fully random, depth-only, normal-only and joint perturbations.
    let scale = params.perturbation;
    for (var t = 0u; t < 5u; t++) {
        let u0 = random01(id.x, id.y, 3u + 3u * t);
        let u1 = random01(id.x, id.y, 4u + 3u * t);
        let u2 = random01(id.x, id.y, 5u + 3u * t);
        var n = plane.xyz;
        var d = plane.w;
        switch t {
            case 0u: { n = random_normal(u0, u1, r); d = random_depth(u2); }
            case 1u: { d = plane.w * (1.0 + scale * (2.0 * u2 - 1.0)); }
            case 2u: { n = normalize(plane.xyz + scale * (random_normal(u0, u1, r))); }
            case 3u: { n = normalize(plane.xyz + scale * (random_normal(u0, u1, r))); d = plane.w * (1.0 + scale * (2.0 * u2 - 1.0)); }
            default: { d = random_depth(u2); }
        }
        n = select(n, -n, dot(n, r) > 0.0);
        if !(d >= params.depth_min && d <= params.depth_max) {
            continue;
        }
        let c = hypothesis_cost(x, y, n, d);
        if c < cost {
            cost = c;
            plane = vec4<f32>(n, d);
        }
    }
    planes[i] = plane;
    costs[i] = cost;
}
