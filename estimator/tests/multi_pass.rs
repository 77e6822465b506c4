//! The multi-pass calibration (`calibration::multi_pass`) on simulated beacon passes: moved
//! out of the module so that the calibration does not depend on the reconstruction and the
//! simulator (the pairs come from `Pass::calibration_pairs`).
use estimator::calibration::multi_pass::{calibrate_passes, MultiPass, PassPairs, SetAsideReason};
use estimator::montecarlo::base_scenario;
use estimator::reconstruction::Pass;
use estimator::sim::{simulate, BiasStep, Scenario};
use estimator::time::{add_seconds, format_utc, parse_utc};
use estimator::Error;
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;

/// Passes of one day: 600 s of beacons every 30 s (21 readings), starting `k·2h47m` after
/// the TLE's day's 18:30, each from its own random attitude and tumble.
fn scenario(k: usize) -> Scenario {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(100 + k as u64);
    let mut sc = base_scenario(600.0, &mut rng, 1000 + k as u64);
    sc.sample_s = 30.0;
    let start = parse_utc(&sc.start).unwrap();
    sc.start = format_utc(&add_seconds(&start, k as f64 * 10_020.0 - 43_200.0));
    sc
}

fn pairs(id: i64, sc: &Scenario, clock_shift_days: f64) -> PassPairs {
    let mut sim = simulate(sc).unwrap();
    // A wrong on-board clock: the same readings, stamped `clock_shift_days` off, so that the
    // orbit and the IGRF are taken at the wrong time.
    for s in &mut sim.telemetry.samples {
        s.time = add_seconds(&s.time, clock_shift_days * 86_400.0);
    }
    let pass = Pass::new(&sim.telemetry, &sim.tle).unwrap();
    let (meas_nt, reference_nt) = pass.calibration_pairs();
    PassPairs {
        id,
        meas_nt,
        reference_nt,
    }
}

/// The Cramér–Rao bound of the bias from all the readings pooled, independently of the fit:
/// `F = Σ u uᵀ/σ²` with `u` the unit vector of `B_meas − ΔB` at the true bias (the Jacobian
/// of `|B_meas − b|`), `σ` the simulated noise; the bound is `√diag F⁻¹`.
fn bound(passes: &[&PassPairs], bias: &Vector3<f64>, noise: f64) -> Vector3<f64> {
    let mut f = Matrix3::zeros();
    for p in passes {
        for m in &p.meas_nt {
            let u = (m - bias).normalize();
            f += u * u.transpose() / (noise * noise);
        }
    }
    let p = f.try_inverse().unwrap();
    Vector3::new(p[(0, 0)].sqrt(), p[(1, 1)].sqrt(), p[(2, 2)].sqrt())
}

fn check_against_truth(m: &MultiPass, used: &[&PassPairs], sc: &Scenario) -> f64 {
    let truth = Vector3::from(sc.mag_bias_nt);
    let crb = bound(used, &truth, sc.mag_noise_nt);
    let mut worst_ratio: f64 = 0.0;
    for i in 0..3 {
        let err = m.bias_nt[i] - truth[i];
        assert!(
            err.abs() < 3.0 * m.bias_sigma_nt[i],
            "axis {i}: {} vs {} ± {}",
            m.bias_nt[i],
            truth[i],
            m.bias_sigma_nt[i]
        );
        assert!(
            m.bias_sigma_nt[i] <= 1.5 * crb[i],
            "axis {i}: σ {} vs bound {}",
            m.bias_sigma_nt[i],
            crb[i]
        );
        worst_ratio = worst_ratio.max(m.bias_sigma_nt[i] / crb[i]);
    }
    worst_ratio
}

/// Eight clean beacon passes of a day: the pooled bias is within 3σ of the truth, its σ at
/// most 1.5× the bound of all 168 readings (and some 3× below a single pass's), nothing
/// is set aside.
#[test]
fn a_day_of_beacon_passes_gives_the_bias_to_its_bound() {
    let scs: Vec<Scenario> = (0..8).map(scenario).collect();
    let passes: Vec<PassPairs> = scs
        .iter()
        .enumerate()
        .map(|(k, sc)| pairs(k as i64 + 1, sc, 0.0))
        .collect();
    assert!(passes.iter().all(|p| p.meas_nt.len() == 21));
    let m = calibrate_passes(&passes).unwrap();
    assert_eq!(m.rounds, 1);
    assert!(
        m.passes.iter().all(|p| p.set_aside.is_none()),
        "{:?}",
        m.passes
    );
    assert_eq!(m.samples + m.readings_set_aside.len(), 168);
    let ratio = check_against_truth(&m, &passes.iter().collect::<Vec<_>>(), &scs[0]);
    eprintln!(
        "8 passes: bias error {:.1?} nT, σ {:.1?} nT, σ/bound ≤ {ratio:.2}, one pass's σ {:.0?} nT",
        (m.bias_nt - Vector3::from(scs[0].mag_bias_nt)).as_slice(),
        m.bias_sigma_nt.as_slice(),
        m.passes[0].own.as_ref().unwrap().sigma_nt
    );
    assert!(ratio > 0.6, "σ suspiciously below the bound: {ratio}");
    let single = m.passes[0].own.as_ref().unwrap().sigma_nt;
    for (pooled, one) in m.bias_sigma_nt.iter().zip(single) {
        assert!(*pooled < one / 2.0, "{pooled} vs {one}");
    }
    assert!(
        (m.residual_rms_nt - 300.0).abs() < 60.0,
        "{}",
        m.residual_rms_nt
    );
}

/// One pass with its clock 76 days off and one whose bias stepped by 2000 nT, among six
/// good ones: both are set aside, each for its own reason, and the bias of the six is
/// within 3σ of the truth with σ at most 1.5× their bound.
#[test]
fn a_wrong_clock_and_a_bias_step_are_set_aside() {
    let scs: Vec<Scenario> = (0..8).map(scenario).collect();
    let mut passes = Vec::new();
    for (k, sc) in scs.iter().enumerate() {
        let mut sc = sc.clone();
        if k == 5 {
            sc.mag_bias_step = Some(BiasStep {
                at_s: 0.0,
                delta_nt: [2000.0, 0.0, 0.0],
            });
        }
        let shift = if k == 2 { 76.0 } else { 0.0 };
        passes.push(pairs(k as i64 + 1, &sc, shift));
    }
    let m = calibrate_passes(&passes).unwrap();
    let reason = |id: i64| m.passes.iter().find(|p| p.id == id).unwrap().set_aside;
    assert_eq!(reason(3), Some(SetAsideReason::Residual), "{:?}", m.passes);
    assert_eq!(reason(6), Some(SetAsideReason::BiasStep), "{:?}", m.passes);
    for id in [1, 2, 4, 5, 7, 8] {
        assert_eq!(reason(id), None, "pass {id}: {:?}", m.passes);
    }
    assert_eq!(m.rounds, 3);
    assert_eq!(m.passes[2].used, 0);
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
    let good: Vec<&PassPairs> = passes.iter().filter(|p| ![3, 6].contains(&p.id)).collect();
    let ratio = check_against_truth(&m, &good, &scs[0]);
    eprintln!(
        "6 of 8 passes: bias error {:.1?} nT, σ {:.1?} nT, σ/bound ≤ {ratio:.2}; set aside: {:?}",
        (m.bias_nt - Vector3::from(scs[0].mag_bias_nt)).as_slice(),
        m.bias_sigma_nt.as_slice(),
        m.passes
            .iter()
            .filter_map(|p| p.detail.clone())
            .collect::<Vec<_>>()
    );
}

/// With only two passes, one of them 76 days off, which is wrong cannot be told: both stay,
/// and a warning says so. With too few readings in all there is no fit, saying how many.
#[test]
fn too_few_passes_to_judge_are_kept_with_a_warning() {
    let passes = vec![pairs(1, &scenario(0), 0.0), pairs(2, &scenario(1), 76.0)];
    let m = calibrate_passes(&passes).unwrap();
    assert!(m.passes.iter().all(|p| p.set_aside.is_none()));
    assert_eq!(m.warnings.len(), 1, "{:?} {:#?}", m.warnings, m.passes);
    let mut short = passes[0].clone();
    short.meas_nt.truncate(9);
    short.reference_nt.truncate(9);
    match calibrate_passes(&[short]) {
        Err(Error::TooFewSamples { usable, needed, .. }) => {
            assert_eq!((usable, needed), (9, 10))
        }
        other => panic!("{other:?}"),
    }
}
