// Weighted normalised cross-correlation from running sums. Binding-free, so PatchMatch's
// matching cost (common/patchmatch.wgsl) and the trainer's multi-view photometric loss share
// it. With weights w over a window and values a, b:
//   mean = Σw·a / Σw,  variance = Σw·a² / Σw − mean²,
//   NCC  = (Σw·a·b / Σw − mean_a·mean_b) / sqrt(variance_a · variance_b).
// CPU twin: worker/src/mvs/patchmatch/cpu.rs (the same operations in the same order).

struct WeightedMoments {
    mean: f32,
    variance: f32,
}

fn weighted_moments(sum_w: f32, sum_wx: f32, sum_wxx: f32) -> WeightedMoments {
    let mean = sum_wx / sum_w;
    return WeightedMoments(mean, sum_wxx / sum_w - mean * mean);
}

fn weighted_ncc(sum_w: f32, a: WeightedMoments, b: WeightedMoments, sum_wab: f32) -> f32 {
    return (sum_wab / sum_w - a.mean * b.mean) / sqrt(a.variance * b.variance);
}
