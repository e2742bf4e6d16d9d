// Float accumulation into the per-Gaussian gradients with native atomic<f32> adds (adapters
// with SHADER_FLOAT32_ATOMIC). Substituted for common/splat_grad_cas.wgsl at pipeline creation.
@group(0) @binding(7) var<storage, read_write> grad_projected: array<atomic<f32>>;

fn grad_add(i: u32, v: f32) {
    if v == 0.0 {
        return;
    }
    atomicAdd(&grad_projected[i], v);
}
