// The SSIM window: an 11x11 Gaussian with sigma 1.5 (the outer product of SSIM_G), and
// SSIM's stabilisers for intensities in [0, 1]. CPU twin: splat::losses::reference.
const SSIM_RADIUS: i32 = 5;
const SSIM_C1: f32 = 1e-4;
const SSIM_C2: f32 = 9e-4;
const SSIM_G: array<f32, 11> = array<f32, 11>(
    1.028380084e-03, 7.598758135e-03, 3.600077213e-02, 1.093606895e-01, 2.130055377e-01,
    2.660117249e-01, 2.130055377e-01, 1.093606895e-01, 3.600077213e-02, 7.598758135e-03,
    1.028380084e-03,
);
