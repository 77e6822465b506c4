//! A priori knowledge of the spacecraft shared by the calibration and the batch
//! reconstruction, so that neither has to reach into the other for it (the calibration is the
//! lower layer: the reconstruction uses it, never the other way round).

/// A priori 1σ of each element of the torquer coupling `C` [nT per A·m²]: weak (an air-core
/// coil a few cm from the magnetometer gives 10⁴–10⁵).
pub const COUPLING_PRIOR_NT_PER_AM2: f64 = 3e5;

/// The largest gyro bias taken as plausible, per axis [deg/s]: SiriusSat's own MEMS gyro reads
/// 5.94 deg/s off on x (the seed), so the bound leaves that margin. A bias found beyond it on a
/// sparse log has absorbed a rotation the samples do not show (`pipeline`'s alias check).
pub const GYRO_BIAS_BOUND_DPS: f64 = 10.0;

/// The 1σ of the residual scale `D` that a bias-only calibration leaves unestimated and carries
/// as a consider parameter, `[scale, non-orthogonality]` per element: the envelope this project
/// designs for (a magnetometer calibrated on the ground to within 1 % in scale and 0.5 % in
/// non-orthogonality, `docs/accuracy.md`'s model errors), taken as uniform, so 1σ = bound/√3.
pub const MAG_SCALE_CONSIDER: [f64; 2] = [
    0.01 / 1.732_050_807_568_877_2,
    0.005 / 1.732_050_807_568_877_2,
];
