//! The Adam kernel equals the CPU Adam on seeded random parameters and gradients (non-finite
//! ones included), over several steps, on awkward sizes.

mod splat_scene;

use comvs_core::testing::Rng;
use comvs_worker::splat::adam::Adam;
use comvs_worker::splat::optimizer::GpuAdam;
use splat_scene::gpu;

#[test]
fn gpu_adam_equals_cpu_adam() {
    let gpu = gpu();
    let stride = 14;
    let mut rng = Rng::new(21);
    for records in [0usize, 1, 19, 5000] {
        let n = records * stride;
        let lr: Vec<f32> = (0..stride).map(|k| 1e-3 * (k + 1) as f32).collect();
        let mut cpu = Adam::with_table(lr.clone(), records);
        let mut values: Vec<f32> = (0..n).map(|_| rng.f64() as f32 * 2.0 - 1.0).collect();
        // A capacity beyond the live records: the kernel must leave the rest alone.
        let spare = 3 * stride;
        let mut padded = values.clone();
        padded.extend(std::iter::repeat_n(7.0f32, spare));
        let gpu_values = gpu.upload("values", &padded).unwrap();
        let mut adam = GpuAdam::new(gpu, n + spare, stride, 1e-15).unwrap();
        adam.set_learning_rates(gpu, &lr);
        for step in 0..4 {
            let mut grads: Vec<f32> = (0..n).map(|_| (rng.f64() as f32 - 0.5) * 10.0).collect();
            if n > 5 {
                grads[3] = f32::NAN;
                grads[5] = f32::INFINITY;
            }
            let mut g_padded = grads.clone();
            g_padded.extend(std::iter::repeat_n(1.0f32, spare));
            let gpu_grads = gpu.upload("grads", &g_padded).unwrap();
            let mut enc = gpu.device.create_command_encoder(&Default::default());
            adam.record_step(gpu, &mut enc, &gpu_values, &gpu_grads, n)
                .unwrap();
            gpu.queue.submit([enc.finish()]);
            cpu.step(&mut values, &grads);
            let got = gpu.read_back(&gpu_values).unwrap();
            for i in 0..n {
                let tol = 1e-6 * (1.0 + values[i].abs());
                assert!(
                    (got[i] - values[i]).abs() <= tol,
                    "{records} records, step {step}, float {i}: GPU {} CPU {}",
                    got[i],
                    values[i]
                );
            }
            assert!(got[n..].iter().all(|&v| v == 7.0), "spare capacity touched");
        }
        if n > 5 {
            let m = gpu.read_back(&adam.m).unwrap();
            assert_eq!(m[3], 0.0, "a NaN gradient leaves the moment alone");
        }
    }
}
