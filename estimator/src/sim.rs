//! The truth simulator behind every test: a scenario (`CONVENTIONS.md`, Simulation scenario
//! file) in, telemetry and the true motion out.
//!
//! The truth propagation evaluates SGP4 (AFSPC mode) and IGRF-14 at every integrator stage and
//! integrates with DOPRI5 at [`Tolerance::TRUTH`]. The on-board controller is ideal: it uses the
//! true attitude, rate and field at each sample and holds its dipole until the next.
use crate::attitude::{attitude_matrix, canonical, AttitudeState, Inertia, Propagator, Quat};
use crate::control::{control_dipole, Gains};
use crate::environment::OrbitEnvironment;
use crate::error::{Error, Result};
use crate::integrate::Tolerance;
use crate::orbit::Tle;
use crate::telemetry::{Sample, Telemetry};
use crate::time::{add_seconds, parse_utc};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// A bias step: from `at_s` on, the magnetometer bias changes by `delta_nT`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BiasStep {
    pub at_s: f64,
    #[serde(rename = "delta_nT")]
    pub delta_nt: [f64; 3],
}

/// The scenario file; keys and units as in `CONVENTIONS.md`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub name: String,
    pub tle: Vec<String>,
    pub start: String,
    pub duration_s: f64,
    pub sample_s: f64,
    pub inertia_kgm2: [[f64; 3]; 3],
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub true_inertia_kgm2: Option<[[f64; 3]; 3]>,
    pub q0: [f64; 4],
    pub omega_rel0_dps: [f64; 3],
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [f64; 3],
    pub gyro_bias_dps: [f64; 3],
    #[serde(rename = "mag_noise_nT")]
    pub mag_noise_nt: f64,
    pub gyro_noise_dps: f64,
    pub seed: u64,
    #[serde(
        default,
        rename = "residual_dipole_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub residual_dipole_am2: Option<[f64; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mag_scale_error: Option<[[f64; 3]; 3]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mag_bias_step: Option<BiasStep>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_omega: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k_a: Option<f64>,
    #[serde(
        default,
        rename = "dipole_max_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub dipole_max_am2: Option<f64>,
    /// Optional: single-axis spikes (telemetry bit errors, interference) in a fraction of the
    /// magnetometer samples.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mag_spikes: Option<Spikes>,
    /// Optional 3×3 `C` [nT per A·m²]: the torquers' own field seen by the magnetometer,
    /// `C·m` with `m` the dipole that flowed while the sample was read (the previous row's).
    #[serde(
        default,
        rename = "torquer_coupling_nT_per_Am2",
        skip_serializing_if = "Option::is_none"
    )]
    pub torquer_coupling_nt_per_am2: Option<[[f64; 3]; 3]>,
    /// Optional: each sample is taken up to ± this many seconds (uniform) off its nominal
    /// time; the time tag records the real instant (to the millisecond).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time_jitter_s: Option<f64>,
    /// Optional: samples in `[from_s, to_s)` are not downlinked (a gap).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap_s: Option<[f64; 2]>,
    /// Optional: the bias drifts, `ΔB(t) = ΔB + r·t + a·sin(2π·t/T_orbit)`, with the linear
    /// rate `r` (on-board magnetic sources warming up) and an orbital thermal term of amplitude
    /// `a` at the orbit's period.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mag_bias_drift: Option<BiasDrift>,
}

/// A drifting bias: `rate_nT_per_h` per axis, and `orbital_nT` per axis, the amplitude of a
/// term at the orbit's period (zero phase at the start).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BiasDrift {
    #[serde(rename = "rate_nT_per_h")]
    pub rate_nt_per_h: [f64; 3],
    #[serde(default, rename = "orbital_nT")]
    pub orbital_nt: [f64; 3],
}

/// Spikes: in a `fraction` of the samples one axis (chosen at random) is off by a magnitude
/// uniform in `[min_nT, max_nT]` with a random sign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Spikes {
    pub fraction: f64,
    #[serde(rename = "min_nT")]
    pub min_nt: f64,
    #[serde(rename = "max_nT")]
    pub max_nt: f64,
}

/// The true state at one sample, as `STEM.truth.json` writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthSample {
    pub t_s: f64,
    /// Orbital → body, scalar last, `q4 ≥ 0`.
    pub q: [f64; 4],
    pub omega_abs_dps: [f64; 3],
    pub omega_rel_dps: [f64; 3],
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [f64; 3],
    #[serde(rename = "b_orb_nT")]
    pub b_orb_nt: [f64; 3],
}

/// What a simulation produces.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub tle: Tle,
    pub telemetry: Telemetry,
    pub truth: Vec<TruthSample>,
}

fn check(ok: bool, key: &'static str, reason: &str) -> Result<()> {
    if ok {
        Ok(())
    } else {
        Err(Error::BadScenario {
            key,
            reason: reason.to_string(),
        })
    }
}

fn finite<const N: usize>(v: &[f64; N]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl Scenario {
    /// Checks every key for values the simulation cannot use.
    pub fn validate(&self) -> Result<()> {
        check(self.tle.len() == 2, "tle", "must hold the two TLE lines")?;
        check(
            self.duration_s.is_finite()
                && self.duration_s >= 0.0
                && self.duration_s <= 86_400.0 * 2.0,
            "duration_s",
            "must be between 0 and 172800 s",
        )?;
        check(
            self.sample_s.is_finite() && self.sample_s >= 0.01 && self.sample_s <= 600.0,
            "sample_s",
            "must be between 0.01 and 600 s",
        )?;
        check(
            (self.duration_s / self.sample_s) <= 200_000.0,
            "sample_s",
            "more than 200000 samples",
        )?;
        check(
            finite(&self.q0) && Quat::from(self.q0).norm() > 1e-6,
            "q0",
            "must be a non-zero finite quaternion",
        )?;
        check(
            finite(&self.omega_rel0_dps),
            "omega_rel0_dps",
            "must be finite",
        )?;
        check(finite(&self.mag_bias_nt), "mag_bias_nT", "must be finite")?;
        check(
            finite(&self.gyro_bias_dps),
            "gyro_bias_dps",
            "must be finite",
        )?;
        check(
            self.mag_noise_nt.is_finite() && self.mag_noise_nt >= 0.0,
            "mag_noise_nT",
            "must be ≥ 0",
        )?;
        check(
            self.gyro_noise_dps.is_finite() && self.gyro_noise_dps >= 0.0,
            "gyro_noise_dps",
            "must be ≥ 0",
        )?;
        if let Some(m) = self.residual_dipole_am2 {
            check(finite(&m), "residual_dipole_Am2", "must be finite")?;
        }
        if let Some(d) = self.mag_scale_error {
            check(d.iter().all(finite), "mag_scale_error", "must be finite")?;
        }
        if let Some(s) = &self.mag_bias_step {
            check(
                s.at_s.is_finite() && finite(&s.delta_nt),
                "mag_bias_step",
                "must be finite",
            )?;
        }
        if let Some(sp) = &self.mag_spikes {
            check(
                (0.0..=0.5).contains(&sp.fraction)
                    && sp.min_nt.is_finite()
                    && sp.max_nt.is_finite()
                    && 0.0 <= sp.min_nt
                    && sp.min_nt <= sp.max_nt,
                "mag_spikes",
                "needs 0 ≤ fraction ≤ 0.5 and 0 ≤ min_nT ≤ max_nT",
            )?;
        }
        if let Some(c) = self.torquer_coupling_nt_per_am2 {
            check(
                c.iter().all(finite),
                "torquer_coupling_nT_per_Am2",
                "must be finite",
            )?;
        }
        if let Some(j) = self.time_jitter_s {
            check(
                j.is_finite() && j >= 0.0 && j < 0.5 * self.sample_s,
                "time_jitter_s",
                "must be ≥ 0 and below half the sampling interval",
            )?;
        }
        if let Some([a, b]) = self.gap_s {
            check(
                a.is_finite() && b.is_finite() && a < b,
                "gap_s",
                "must be [from_s, to_s] with from_s < to_s",
            )?;
        }
        match (self.k_omega, self.k_a, self.dipole_max_am2) {
            (None, None, _) => {}
            (Some(kw), Some(ka), Some(m)) => {
                check(
                    kw.is_finite() && ka.is_finite(),
                    "k_omega",
                    "gains must be finite",
                )?;
                check(m.is_finite() && m > 0.0, "dipole_max_Am2", "must be > 0")?;
            }
            (Some(_), Some(_), None) => {
                return Err(Error::BadScenario {
                    key: "dipole_max_Am2",
                    reason: "is required when control runs".into(),
                })
            }
            _ => {
                return Err(Error::BadScenario {
                    key: "k_a",
                    reason: "k_omega and k_a go together".into(),
                })
            }
        }
        Ok(())
    }

    /// The magnetometer bias at `t_s` [nT], with the step and the drift when there are.
    pub fn mag_bias_at(&self, t_s: f64) -> Vector3<f64> {
        let mut b = Vector3::from(self.mag_bias_nt);
        if let Some(step) = &self.mag_bias_step {
            if t_s >= step.at_s {
                b += Vector3::from(step.delta_nt);
            }
        }
        if let Some(d) = &self.mag_bias_drift {
            let phase = std::f64::consts::TAU * t_s / self.orbit_period_s();
            b += Vector3::from(d.rate_nt_per_h) * (t_s / 3600.0)
                + Vector3::from(d.orbital_nt) * phase.sin();
        }
        b
    }

    /// The orbit's period from the TLE's mean motion (line 2, columns 53–63, rev/day) [s];
    /// 5 520 s (92 min) where it cannot be read.
    pub fn orbit_period_s(&self) -> f64 {
        self.tle
            .iter()
            .find(|l| l.starts_with('2'))
            .and_then(|l| l.get(52..63))
            .and_then(|m| m.trim().parse::<f64>().ok())
            .filter(|m| *m > 0.0)
            .map_or(5520.0, |m| 86_400.0 / m)
    }
}

fn to_array3(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The sample times `k·sample_s` [s], with the time-tag jitter (uniform in ±`time_jitter_s`,
/// from its own generator so that adding jitter leaves the noise of a scenario unchanged) on
/// all but the first, in whole milliseconds as a time tag carries them.
fn sample_times(scenario: &Scenario, n: usize) -> Vec<f64> {
    let mut jitter_rng = ChaCha8Rng::seed_from_u64(scenario.seed ^ 0x0717_7e42);
    let jitter = scenario.time_jitter_s.unwrap_or(0.0);
    (0..=n)
        .map(|k| {
            let t = k as f64 * scenario.sample_s;
            if jitter > 0.0 && k > 0 {
                ((t + jitter_rng.random_range(-jitter..jitter)) * 1e3).round() / 1e3
            } else {
                t
            }
        })
        .collect()
}

/// A spike on one sample, drawn from `rng` (in this order): whether there is one (with
/// probability `fraction`), its axis, its size uniform in `[min_nT, max_nT]`, its sign.
fn spike(sp: &Spikes, rng: &mut ChaCha8Rng) -> Option<(usize, f64)> {
    if !rng.random_bool(sp.fraction) {
        return None;
    }
    let axis = rng.random_range(0..3);
    let size = if sp.max_nt > sp.min_nt {
        rng.random_range(sp.min_nt..sp.max_nt)
    } else {
        sp.min_nt
    };
    Some((axis, if rng.random_bool(0.5) { size } else { -size }))
}

/// The inertia the simulated body has: `true_inertia_kgm2`, else the nominal `inertia_kgm2`
/// (which must be a valid inertia either way: the estimators are told it).
fn true_inertia(scenario: &Scenario) -> Result<Inertia> {
    Inertia::from_rows(&scenario.inertia_kgm2).map_err(|e| Error::BadScenario {
        key: "inertia_kgm2",
        reason: e.to_string(),
    })?;
    Inertia::from_rows(&scenario.true_inertia_kgm2.unwrap_or(scenario.inertia_kgm2)).map_err(|e| {
        Error::BadScenario {
            key: "true_inertia_kgm2",
            reason: e.to_string(),
        }
    })
}

/// Runs a scenario: samples at `start + k·sample_s`, `k = 0 … duration_s/sample_s`.
///
/// Measurements: `B_meas = (I + D)·A·B_O + ΔB(t) + η_B`, `ω_meas = Ω + Δω + η_ω`
/// (`CONVENTIONS.md`, Sensors); noise from ChaCha8 seeded with `seed`, per sample in the order
/// magnetometer x, y, z then gyro x, y, z.
pub fn simulate(scenario: &Scenario) -> Result<Simulation> {
    scenario.validate()?;
    let tle = Tle::parse(&format!(
        "{}\n{}\n{}",
        scenario.name, scenario.tle[0], scenario.tle[1]
    ))?;
    let start = parse_utc(&scenario.start).map_err(|e| Error::BadScenario {
        key: "start",
        reason: e.to_string(),
    })?;
    let inertia = true_inertia(scenario)?;
    let env = OrbitEnvironment::new(tle.clone(), start)?;
    let n = (scenario.duration_s / scenario.sample_s + 1e-9).floor() as usize;
    let scale = Matrix3::identity()
        + scenario
            .mag_scale_error
            .map(|d| Matrix3::from_fn(|i, j| d[i][j]))
            .unwrap_or_else(Matrix3::zeros);
    let residual = scenario
        .residual_dipole_am2
        .map(Vector3::from)
        .unwrap_or_else(Vector3::zeros);
    let control = match (scenario.k_omega, scenario.k_a, scenario.dipole_max_am2) {
        (Some(k_omega), Some(k_a), Some(m)) => Some((Gains { k_omega, k_a }, m)),
        _ => None,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(scenario.seed);
    let normal = |sigma: f64, key: &'static str| {
        Normal::new(0.0, sigma).map_err(|e| Error::BadScenario {
            key,
            reason: e.to_string(),
        })
    };
    let mag_noise = normal(scenario.mag_noise_nt, "mag_noise_nT")?;
    let gyro_noise = normal(scenario.gyro_noise_dps, "gyro_noise_dps")?;

    let coupling = scenario
        .torquer_coupling_nt_per_am2
        .map(|c| Matrix3::from_fn(|i, j| c[i][j]))
        .unwrap_or_else(Matrix3::zeros);
    // Extra random streams get their own generators so that adding spikes or jitter leaves
    // the noise of an existing scenario unchanged.
    let mut spike_rng = ChaCha8Rng::seed_from_u64(scenario.seed ^ 0x5eed_5b1e);
    let times = sample_times(scenario, n);
    let mut previous_dipole = Vector3::zeros();
    let mut prop = Propagator::new(&inertia, &env, Tolerance::TRUTH);
    let first = env.point(0.0)?;
    let mut state = AttitudeState::from_relative(
        Quat::from(scenario.q0),
        Vector3::from(scenario.omega_rel0_dps).map(f64::to_radians),
        first.sample.w_orb_rad_s,
    );
    let mut telemetry = Telemetry {
        has_gyro: true,
        has_dipole: control.is_some(),
        ..Default::default()
    };
    let mut truth = Vec::with_capacity(n + 1);
    for k in 0..=n {
        let t_s = times[k];
        let point = if k == 0 {
            first.clone()
        } else {
            env.point(t_s)?
        };
        let a = attitude_matrix(&state.q);
        let b_body_nt = a * point.sample.b_orb_nt;
        let omega_rel = state.omega_rel_rad_s(point.sample.w_orb_rad_s);
        let bias = scenario.mag_bias_at(t_s);
        let mut mag = scale * b_body_nt + bias + coupling * previous_dipole;
        for x in mag.iter_mut() {
            *x += mag_noise.sample(&mut rng);
        }
        if let Some((axis, spike_nt)) = scenario
            .mag_spikes
            .as_ref()
            .and_then(|sp| spike(sp, &mut spike_rng))
        {
            mag[axis] += spike_nt;
        }
        let mut gyro =
            state.omega_abs_rad_s.map(f64::to_degrees) + Vector3::from(scenario.gyro_bias_dps);
        for x in gyro.iter_mut() {
            *x += gyro_noise.sample(&mut rng);
        }
        let dipole = control
            .map(|(g, m_max)| control_dipole(&g, &(b_body_nt * 1e-9), &omega_rel, &state.q, m_max));
        let in_gap = scenario.gap_s.is_some_and(|[a, b]| (a..b).contains(&t_s));
        if !in_gap {
            telemetry.samples.push(Sample {
                time: add_seconds(&start, t_s),
                mag_nt: to_array3(&mag).map(Some),
                gyro_dps: to_array3(&gyro).map(Some),
                dipole_am2: dipole.map(|d| to_array3(&d).map(Some)).unwrap_or([None; 3]),
                extra: Vec::new(),
            });
            let q = canonical(&state.q);
            truth.push(TruthSample {
                t_s,
                q: [q.x, q.y, q.z, q.w],
                omega_abs_dps: to_array3(&state.omega_abs_rad_s.map(f64::to_degrees)),
                omega_rel_dps: to_array3(&omega_rel.map(f64::to_degrees)),
                mag_bias_nt: to_array3(&bias),
                b_orb_nt: to_array3(&point.sample.b_orb_nt),
            });
        }
        previous_dipole = dipole.unwrap_or_else(Vector3::zeros);
        if k < n {
            let applied = previous_dipole + residual;
            state = prop.step(&state, t_s, times[k + 1], &applied)?;
        }
    }
    Ok(Simulation {
        tle,
        telemetry,
        truth,
    })
}

/// Puts the model errors a real CubeSat has into a scenario, drawn from `rng`: the true
/// inertia off by 5–10 % per axis (`D·J·D`, `D` diagonal) with products of inertia up to
/// 0.1e-3 kg·m² besides the nominal one, a residual dipole of 2–5 mA·m² in a random direction,
/// and magnetometer scale errors up to 1 % with non-orthogonality up to 0.5 %. The ranges are
/// those of the project's accuracy targets (`docs/accuracy.md`).
pub fn add_model_errors(sc: &mut Scenario, rng: &mut impl Rng) {
    let j = Matrix3::from_fn(|i, k| sc.inertia_kgm2[i][k]);
    let d = Matrix3::from_diagonal(&Vector3::from_fn(|_, _| {
        let sign: f64 = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        (1.0 + sign * rng.random_range(0.05..0.10)).sqrt()
    }));
    let mut jt = d * j * d;
    for (r, c) in [(0, 2), (1, 2)] {
        let v = rng.random_range(-0.1e-3..0.1e-3);
        jt[(r, c)] += v;
        jt[(c, r)] += v;
    }
    sc.true_inertia_kgm2 = Some(std::array::from_fn(|r| std::array::from_fn(|c| jt[(r, c)])));
    let dir = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
    )
    .normalize();
    let m = dir * rng.random_range(0.002..0.005);
    sc.residual_dipole_am2 = Some([m.x, m.y, m.z]);
    let mut s = [[0.0; 3]; 3];
    for (r, row) in s.iter_mut().enumerate() {
        row[r] = rng.random_range(-0.01..0.01);
    }
    for (r, c) in [(0, 1), (0, 2), (1, 2)] {
        let v = rng.random_range(-0.005..0.005);
        s[r][c] = v;
        s[c][r] = v;
    }
    sc.mag_scale_error = Some(s);
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn scenario() -> Scenario {
        Scenario {
            name: "SIRIUSSAT-1".into(),
            tle: vec![
                "1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999".into(),
                "2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869".into(),
            ],
            start: "2019-10-24T18:30:00Z".into(),
            duration_s: 120.0,
            sample_s: 1.0,
            inertia_kgm2: [
                [6.9e-3, 0.3e-3, 0.0],
                [0.3e-3, 6.9e-3, 0.0],
                [0.0, 0.0, 2.9e-3],
            ],
            true_inertia_kgm2: None,
            q0: [0.3, -0.5, 0.2, 0.78],
            omega_rel0_dps: [2.0, -3.0, 4.0],
            mag_bias_nt: [4980.0, -560.0, -4710.0],
            gyro_bias_dps: [5.94, 1.72, 1.28],
            mag_noise_nt: 0.0,
            gyro_noise_dps: 0.0,
            seed: 11,
            residual_dipole_am2: None,
            mag_scale_error: None,
            mag_bias_step: Some(BiasStep {
                at_s: 60.0,
                delta_nt: [2000.0, 0.0, 0.0],
            }),
            k_omega: None,
            k_a: None,
            dipole_max_am2: None,
            mag_spikes: None,
            torquer_coupling_nt_per_am2: None,
            time_jitter_s: None,
            gap_s: None,
            mag_bias_drift: None,
        }
    }

    #[test]
    fn noise_free_field_is_a_b_orb_plus_bias() {
        let sim = simulate(&scenario()).unwrap();
        assert_eq!(sim.truth.len(), 121);
        for (s, t) in sim.telemetry.samples.iter().zip(&sim.truth) {
            let model = attitude_matrix(&Quat::from(t.q)) * Vector3::from(t.b_orb_nt)
                + Vector3::from(t.mag_bias_nt);
            let meas = Vector3::new(
                s.mag_nt[0].unwrap(),
                s.mag_nt[1].unwrap(),
                s.mag_nt[2].unwrap(),
            );
            assert!(
                (meas - model).norm() < 1e-6,
                "t={} {meas} vs {model}",
                t.t_s
            );
        }
        assert_eq!(sim.truth[61].mag_bias_nt[0], 6980.0);
        let b = Vector3::from(sim.truth[0].b_orb_nt).norm();
        assert!((15_000.0..65_000.0).contains(&b), "{b}");
    }

    #[test]
    fn rejects_bad_keys() {
        let mut s = scenario();
        s.sample_s = 0.0;
        assert!(matches!(
            simulate(&s),
            Err(Error::BadScenario {
                key: "sample_s",
                ..
            })
        ));
        let mut s = scenario();
        s.k_omega = Some(1.0);
        assert!(matches!(
            simulate(&s),
            Err(Error::BadScenario { key: "k_a", .. })
        ));
        let mut s = scenario();
        s.inertia_kgm2[2][2] = -1.0;
        assert!(matches!(
            simulate(&s),
            Err(Error::BadScenario {
                key: "inertia_kgm2",
                ..
            })
        ));
    }
}
