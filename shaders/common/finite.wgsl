// Finiteness tests. A bit test on the exponent: WGSL implementations may assume floats are
// finite, so x != x (or a comparison NaN fails) can be folded away.
fn is_finite(x: f32) -> bool {
    return (bitcast<u32>(x) & 0x7f800000u) != 0x7f800000u;
}

fn finite3(v: vec3<f32>) -> bool {
    return is_finite(v.x) && is_finite(v.y) && is_finite(v.z);
}
