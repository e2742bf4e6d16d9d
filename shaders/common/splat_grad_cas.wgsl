// Float accumulation into the per-Gaussian gradients by a compare-exchange loop on the bits:
// portable to every adapter. Alternative: common/splat_grad_native.wgsl.
@group(0) @binding(7) var<storage, read_write> grad_projected: array<atomic<u32>>;

fn grad_add(i: u32, v: f32) {
    if v == 0.0 {
        return;
    }
    var old = atomicLoad(&grad_projected[i]);
    loop {
        let r = atomicCompareExchangeWeak(&grad_projected[i], old, bitcast<u32>(bitcast<f32>(old) + v));
        if r.exchanged {
            break;
        }
        old = r.old_value;
    }
}
