//! The global search: starts for the rate, the inertia and the attitude, short-window fits from
//! every attitude start, the growth of the best ones' windows to the whole pass, and the
//! decision which extras the pass observes.
use super::model::{resize_extras, Extras, InertiaModel, Pass};
use super::problem::{
    Batch, COUPLING_PRIOR_NT_PER_AM2, DIPOLE_PRIOR_AM2, FIT_SETTINGS, HUBER_K, INERTIA_PRIOR,
    MAG_SCALE_PRIOR,
};
use super::BatchOptions;
use crate::attitude::{skew, Inertia, Quat};
use crate::calibration::Calibration;
use crate::error::{Error, Result};
use crate::least_squares::{covariance, solve, Normal, Problem, Settings, Solution, Termination};
use nalgebra::{DVector, Matrix3, Vector3};

/// The extras join the search once the window reaches this long [s].
const EXTRAS_FROM_S: f64 = 50.0;
/// A bias step's three parameters join the fit once the window has this many samples past it.
pub(super) const STEP_JOINS_AFTER_SAMPLES: usize = 30;
/// The first window spans this much tumble (1.5 turns) [deg]: long enough to fix the attitude,
/// short enough that a 10 % inertia error has not yet shifted the motion's phase.
const FIRST_WINDOW_TUMBLE_DEG: f64 = 540.0;
/// The shortest first window [s] (the longest is `BatchOptions::first_window` seconds).
const MIN_FIRST_WINDOW_S: f64 = 40.0;
/// A first window holds at least the samples of its first [`SPARSE_FIRST_WINDOW_S`], between
/// these many, however far apart (the nine parameters of the start need several field
/// directions, and a window much longer than a few turns lets a model error shift the phase).
const MIN_FIRST_WINDOW_SAMPLES: usize = 15;
const MAX_FIRST_WINDOW_FLOOR_SAMPLES: usize = 30;
const SPARSE_FIRST_WINDOW_S: f64 = 300.0;
/// Below this the first window is not shortened to the pass [samples].
const FIRST_WINDOW_FLOOR_SAMPLES: usize = 10;
/// Two rate starts within this of each other are one [rad/s].
const SAME_RATE_RAD_S: f64 = 0.002;
/// Two starts within this of each other are one [rad].
const SAME_START_RAD: f64 = 0.02;
/// The best starts carried into the window growth.
const GROWN_STARTS: usize = 3;
/// Of those, how many grow side by side (one core each).
const PARALLEL_STARTS: usize = 2;
/// The window growth's step: the window doubles while the fit stays at the noise level.
const GROWTH_FACTOR: f64 = 2.0;
/// Where it does not, the step is shortened by its square root (×1.41, ×1.19) while it is
/// above this.
const MIN_GROWTH_FACTOR: f64 = 1.25;
/// A step that would take the window past this fraction of the pass takes the whole pass.
const WHOLE_PASS_FRACTION: f64 = 0.7;
/// A fit whose inlier RMS is within this many noise σ is still on the motion.
const ON_MOTION_SIGMA: f64 = 1.5;
/// A whole-pass fit within this many noise σ is at the global minimum: no other start is tried.
const GLOBAL_MINIMUM_SIGMA: f64 = 1.1;
/// Iteration budget of the intermediate windows (which only need to be near their minimum
/// for the next to start) and their relative cost tolerance.
const INTERMEDIATE_MAX_ITERATIONS: usize = 15;
const INTERMEDIATE_COST_TOLERANCE: f64 = 1e-6;
/// Rounds of the decision which extras are kept.
const EXTRAS_ROUNDS: usize = 2;
/// An extra is kept where its posterior σ is below this fraction of its prior σ.
const OBSERVABLE_PRIOR_FRACTION: f64 = 0.5;
/// Central differences of the field are used for the rate where they span at most this long
/// [s], or where the field direction turns by at most [`MAX_DIFFERENCE_TURN_DEG`] across them:
/// the chord's error grows with the turn, not with time, and is corrected for a rotation at a
/// constant rate (`(b₊ − b₋)/2h = (sin φ/φ)·Ḃ`, φ half the turn), exact where the axis is normal
/// to the field and a start otherwise.
const MAX_DIFFERENCE_SPAN_S: f64 = 4.0;
const MAX_DIFFERENCE_TURN_DEG: f64 = 90.0;
/// The search over the rate along the field: steps of this fraction of the differences' rate,
/// at least [`RATE_SEARCH_MIN_STEP_DPS`] [deg/s], at these multiples of the step.
const RATE_SEARCH_FRACTION: f64 = 0.3;
const RATE_SEARCH_MIN_STEP_DPS: f64 = 0.25;
const RATE_SEARCH_STEPS: [f64; 2] = [1.0, -1.0];
/// Samples of the field's rotation that give the rate without a gyro.
const EARLY_RATE_SAMPLES: usize = 6;
/// The gyro rate start is the first reading among this many samples.
const FIRST_GYRO_WITHIN_SAMPLES: usize = 5;
/// A smoothing window with samples further apart than this on average is a gap [s].
const MAX_SAMPLE_SPACING_S: f64 = 2.5;
/// Every how many samples (at 1 Hz; seconds otherwise) the inertia guess takes an equation.
const INERTIA_GUESS_STRIDE_SAMPLES: usize = 3;
/// The inertia guess needs this many equations.
const MIN_INERTIA_GUESS_SAMPLES: usize = 100;
/// Half width of the gyro smoothing and of the central differences of the torque-free inertia
/// guess [s at 1 Hz: samples there, their span in seconds at other spacings].
const SMOOTHING_HALF_WIDTH_SAMPLES: usize = 5;
/// The torqued inertia guess integrates Euler's equations over windows of this many samples.
const INERTIA_GUESS_SPAN_SAMPLES: usize = 40;
/// Half width of the means at the inertia guess's window ends [samples].
const INERTIA_GUESS_END_HALF_WIDTH_SAMPLES: usize = 10;
/// An inertia guess beyond this many prior σ is a failed guess, not an inertia.
const INERTIA_GUESS_LIMIT_SIGMA: f64 = 2.0;

/// One step of the window growth: the fit so far.
struct Stage {
    q: Quat,
    x: DVector<f64>,
    extras: Extras,
    window: usize,
    rms_nt: f64,
    solution: Option<Solution>,
}

/// A short-window fit from one start: its cost, attitude, parameters, solution and RMS.
type Candidate = (f64, Quat, DVector<f64>, Solution, f64);

/// The reference attitude, the parameters, the extras kept, and how the last robust fit over
/// the whole pass ended.
type Chosen = (Quat, DVector<f64>, Extras, Option<(Termination, usize)>);

/// What the search found, with what the final stages over the whole pass need.
pub(super) struct Found {
    /// The inertia model the search ran on (the gyro's estimate where there is one).
    pub(super) inertia: InertiaModel,
    pub(super) mask: Vec<[bool; 3]>,
    /// Samples of the known bias steps, ascending.
    pub(super) steps_at: Vec<usize>,
    /// The coupling held while the batch does not estimate one (the calibration's).
    pub(super) coupling_fixed: Matrix3<f64>,
    pub(super) noise_nt: f64,
    pub(super) q_ref: Quat,
    pub(super) x: DVector<f64>,
    pub(super) extras: Extras,
    /// How the robust fit over the whole pass ended, when it did.
    pub(super) full_fit: Option<(Termination, usize)>,
}

/// What every fit of the search shares.
struct Search<'a> {
    pass: &'a Pass,
    inertia: &'a InertiaModel,
    options: &'a BatchOptions,
    mask: &'a [[bool; 3]],
    steps_at: &'a [usize],
    c0: Matrix3<f64>,
    noise_nt: f64,
    first_window: usize,
    /// The extras of the first-window fits (none, or the residual dipole).
    first_extras: Extras,
    omega0: Vector3<f64>,
    bias0: Vector3<f64>,
}

/// The global search of [`super::reconstruct`], up to the choice of the extras.
pub(super) fn search(
    pass: &Pass,
    nominal_inertia: &Matrix3<f64>,
    calibration: &Calibration,
    options: &BatchOptions,
) -> Result<Found> {
    let inertia = InertiaModel::new(*nominal_inertia);
    let bias0 = calibration.bias_nt;
    let (rates, gyro_bias0) =
        rate_guess(pass, &bias0, nominal_inertia).ok_or_else(|| Error::NotObservable {
            what: "angular velocity",
            reason: rate_unobservable_reason(pass, &bias0),
        })?;
    let p_guess = gyro_bias0
        .filter(|_| options.extras.inertia)
        .and_then(|b| inertia_guess(pass, &inertia, &b, &bias0, options.extras.has_scale()))
        .unwrap_or([0.0; 6]);
    // The search runs on the gyro's inertia estimate where there is one (the prior of the
    // inertia parameters is then centred on it).
    let inertia = if p_guess == [0.0; 6] {
        inertia
    } else {
        match Inertia::new(inertia.tensor(&p_guess)) {
            Ok(j) => InertiaModel::new(j.j_kgm2),
            Err(_) => inertia,
        }
    };
    let mask = pass.mag_inlier.clone();
    let mut steps_at: Vec<usize> = options
        .bias_steps_at
        .iter()
        .copied()
        .filter(|k| *k > 0 && *k < pass.len())
        .collect();
    steps_at.sort_unstable();
    steps_at.dedup();
    let starts = attitude_starts(pass, &bias0, options.attitude_starts.max(1)).ok_or(
        Error::TooFewSamples {
            usable: 0,
            total: pass.len(),
            needed: 1,
        },
    )?;
    // The first window in time (1.5 turns, within [40 s, first_window s]), then in the samples
    // that fall in it, at least MIN_FIRST_WINDOW_SAMPLES of them however sparse the pass.
    let first_window = |omega0: &Vector3<f64>| {
        let tumble_s = FIRST_WINDOW_TUMBLE_DEG / omega0.norm().to_degrees().max(1e-3);
        let longest_s = (options.first_window as f64).max(MIN_FIRST_WINDOW_S);
        let window_s = tumble_s.clamp(MIN_FIRST_WINDOW_S, longest_s);
        let t0 = pass.t_s.first().copied().unwrap_or(0.0);
        let floor = pass
            .t_s
            .partition_point(|t| *t - t0 < SPARSE_FIRST_WINDOW_S)
            .clamp(MIN_FIRST_WINDOW_SAMPLES, MAX_FIRST_WINDOW_FLOOR_SAMPLES);
        pass.t_s
            .partition_point(|t| *t - t0 < window_s - 0.5)
            .max(floor)
            .min(pass.len())
            .max(FIRST_WINDOW_FLOOR_SAMPLES)
    };
    // The search holds the calibration's coupling (its isotropic part, which the scalar test
    // cannot see, is zero); the batch's own `C` joins with the other extras once the window
    // reaches `EXTRAS_FROM_S`, starting from it.
    let c0 = calibration
        .coupling
        .filter(|_| options.extras.coupling)
        .unwrap_or_else(Matrix3::zeros);
    let noise_nt = calibration.residual_rms_nt.max(1.0);
    // Each rate start in turn until one reaches the noise: the second is tried only where the
    // first lost the motion (at 1 Hz they agree, or the first is found). Where none does, the
    // rate starts again with the residual dipole in the first-window fits: over a window of
    // minutes its torque (a few mA·m² in 40 µT, against a slow tumble's momentum) shifts the
    // motion's phase enough that the fit without it settles on a wrong rate, while on a log
    // the dipole does not disturb, the short fit with three more free parameters can wander
    // to a wrong minimum: so it is the second round, not the first.
    let first_extras = [
        Extras::default(),
        Extras {
            residual_dipole: true,
            ..Extras::default()
        },
    ];
    let rounds = if options.extras.residual_dipole { 2 } else { 1 };
    let tries = first_extras[..rounds]
        .iter()
        .flat_map(|e| rates.iter().map(move |w| (*e, *w)));
    let mut found: Option<(Stage, Search)> = None;
    let mut last_err = None;
    for (first_extras, omega0) in tries {
        let s = Search {
            pass,
            inertia: &inertia,
            options,
            mask: &mask,
            steps_at: &steps_at,
            c0,
            noise_nt,
            first_window: first_window(&omega0),
            first_extras,
            omega0,
            bias0,
        };
        match s.best(&starts) {
            Ok(stage) => {
                let at_noise = stage.rms_nt < ON_MOTION_SIGMA * noise_nt;
                if found.as_ref().is_none_or(|(b, _)| stage.rms_nt < b.rms_nt) {
                    found = Some((stage, s));
                }
                if at_noise {
                    break;
                }
            }
            Err(e) => last_err = Some(e),
        }
    }
    let Some((best, s)) = found else {
        return Err(last_err.unwrap_or(Error::NotConverged {
            iterations: 0,
            rms_nt: f64::NAN,
            termination: "no start converged",
        }));
    };
    let (q_ref, x, extras, full_fit) = s.keep_observable_extras(best)?;
    Ok(Found {
        inertia,
        mask,
        steps_at,
        coupling_fixed: c0,
        noise_nt,
        q_ref,
        x,
        extras,
        full_fit,
    })
}

impl Search<'_> {
    /// The problem over the first `window` samples.
    fn batch(&self, q_ref: Quat, window: usize, extras: Extras) -> Batch<'_> {
        Batch {
            pass: self.pass,
            inertia: self.inertia,
            q_ref,
            window,
            extras,
            noise_nt: self.noise_nt,
            mask: self.mask,
            huber_k: HUBER_K,
            step_at: &self.steps_at[..extras.bias_steps],
            coupling_fixed: self.c0,
        }
    }

    /// The fit of one attitude start on the first window (with [`Search::first_extras`] as MAP
    /// parameters from zero). The candidate carries the nine state-and-bias parameters only: the
    /// short window's dipole is a poor start for the growth, which fits it again from zero.
    fn fit_start(&self, q: &Quat) -> Option<Candidate> {
        let extras = self.first_extras;
        let mut problem = self.batch(*q, self.first_window, extras);
        let (omega0, bias0) = (self.omega0, self.bias0);
        let x0 = DVector::from_vec(vec![
            0.0, 0.0, 0.0, omega0.x, omega0.y, omega0.z, bias0.x, bias0.y, bias0.z,
        ]);
        let x0 = resize_extras(&x0, Extras::default(), extras);
        let sol = solve(&mut problem, x0, &FIT_SETTINGS).ok()?;
        let q0 = problem.decode(&sol.x).q0;
        let rms = problem.inlier_rms(&sol.x);
        let mut x = resize_extras(&sol.x, extras, Extras::default());
        x.rows_mut(0, 3).fill(0.0);
        Some((sol.normal.cost, q0, x, sol, rms))
    }

    /// Short-window fits from every start, ranked by cost, then the window grown from the best
    /// to the whole pass.
    fn best(&self, starts: &[Quat]) -> Result<Stage> {
        let pass = self.pass;
        let noise_nt = self.noise_nt;
        let mut candidates: Vec<Candidate> = Vec::new();
        // Each start is fitted on the first window; two threads share the starts.
        let (odd, even): (Vec<_>, Vec<_>) =
            starts.iter().enumerate().partition(|(i, _)| i % 2 == 1);
        std::thread::scope(|s| {
            let other = s.spawn(|| {
                odd.iter()
                    .filter_map(|(_, q)| self.fit_start(q))
                    .collect::<Vec<_>>()
            });
            candidates.extend(even.iter().filter_map(|(_, q)| self.fit_start(q)));
            if let Ok(more) = other.join() {
                candidates.extend(more);
            }
        });
        candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
        candidates
            .dedup_by(|a, b| crate::attitude::attitude_error_rad(&a.1, &b.1) < SAME_START_RAD);

        // Grow the window from the best starts; the extras join once the window is long enough
        // for the model errors to show (a few minutes), as MAP parameters with their priors.
        let mut complete: Option<Stage> = None;
        let mut lost: Vec<Stage> = Vec::new();
        let starts: Vec<Stage> = candidates
            .into_iter()
            .take(GROWN_STARTS)
            .map(|(_, q, x, sol, rms_nt)| Stage {
                q,
                x,
                extras: Extras::default(),
                window: self.first_window,
                rms_nt,
                solution: Some(sol),
            })
            .collect();
        // The two best starts grow side by side (one core each): when the first has lost the
        // motion the second is ready; the third only if neither reaches the end.
        let mut grown: Vec<Stage> = Vec::new();
        let mut rest = starts.into_iter();
        let pair: Vec<Stage> = rest.by_ref().take(PARALLEL_STARTS).collect();
        std::thread::scope(|s| {
            let handles: Vec<_> = pair
                .into_iter()
                .map(|st| s.spawn(|| self.grow(st, true)))
                .collect();
            for h in handles {
                if let Ok(st) = h.join() {
                    grown.push(st);
                }
            }
        });
        // The pair grown side by side is judged as one: the first at the noise level does not
        // hide a second that reached it with a smaller residual (a near miss of a model error
        // can sit just under the noise threshold).
        let in_hand = grown.len();
        let mut pending = grown.into_iter().chain(std::iter::from_fn(|| {
            rest.next().map(|st| self.grow(st, true))
        }));
        let mut judged = 0;
        let mut found_minimum = false;
        for stage in pending.by_ref() {
            judged += 1;
            if stage.window < pass.len() || stage.solution.is_none() {
                lost.push(stage);
            } else {
                // Clearly at the noise: no other start can do better. Between 1.1σ and 1.5σ the
                // next starts are tried too (a model error or a step can leave a near miss there).
                found_minimum |= stage.rms_nt < GLOBAL_MINIMUM_SIGMA * noise_nt;
                if complete.as_ref().is_none_or(|c| stage.rms_nt < c.rms_nt) {
                    complete = Some(stage);
                }
            }
            // At the noise level of the calibration residual: the global minimum, once every
            // start already in hand has been seen.
            if found_minimum && judged >= in_hand {
                break;
            }
        }
        drop(pending);
        // No start reached the end at the noise level: carry the one that went furthest with the
        // smallest residual to the end regardless, and report what it gives.
        Ok(match complete {
            Some(c) if c.rms_nt < ON_MOTION_SIGMA * noise_nt => c,
            other => {
                lost.sort_by(|a, b| b.window.cmp(&a.window).then(a.rms_nt.total_cmp(&b.rms_nt)));
                let carried = lost.into_iter().next().map(|s| self.grow(s, false));
                match (other, carried) {
                    (Some(c), Some(l)) if l.solution.is_some() && l.rms_nt < c.rms_nt => l,
                    (Some(c), _) => c,
                    (None, Some(l)) if l.solution.is_some() => l,
                    _ => {
                        return Err(Error::NotConverged {
                            iterations: 0,
                            rms_nt: f64::NAN,
                            termination: "no start converged",
                        })
                    }
                }
            }
        })
    }

    /// One step of the growth: the fit over `window` samples from the stage before.
    fn attempt(&self, stage: &Stage, window: usize) -> Stage {
        let (pass, options, c0) = (self.pass, self.options, self.c0);
        let mut x = stage.x.clone();
        let mut extras = stage.extras;
        let without_steps = Extras {
            bias_steps: 0,
            ..extras
        };
        if pass.t_s[window - 1] >= EXTRAS_FROM_S && without_steps != options.extras {
            let to = Extras {
                bias_steps: extras.bias_steps,
                ..options.extras
            };
            let adds_coupling = to.coupling && !extras.coupling;
            x = resize_extras(&x, extras, to);
            if adds_coupling {
                for r in 0..3 {
                    for c in 0..3 {
                        x[to.coupling_at() + 3 * r + c] = c0[(r, c)];
                    }
                }
            }
            extras = to;
        }
        let n_steps = self
            .steps_at
            .iter()
            .filter(|a| **a + STEP_JOINS_AFTER_SAMPLES < window)
            .count();
        if n_steps != extras.bias_steps {
            let to = Extras {
                bias_steps: n_steps,
                ..extras
            };
            x = resize_extras(&x, extras, to);
            extras = to;
        }
        let mut problem = self.batch(stage.q, window, extras);
        // A start that needs more than this many iterations to follow a longer window has lost
        // the motion; the whole-pass fit gets the full budget.
        let budget = if window == pass.len() {
            FIT_SETTINGS
        } else {
            // Intermediate windows only need to be near their minimum for the next to start.
            Settings {
                max_iterations: INTERMEDIATE_MAX_ITERATIONS,
                cost_tolerance: INTERMEDIATE_COST_TOLERANCE,
                ..FIT_SETTINGS
            }
        };
        let Ok(sol) = solve(&mut problem, x.clone(), &budget) else {
            return Stage {
                q: stage.q,
                x,
                extras,
                window,
                rms_nt: f64::INFINITY,
                solution: None,
            };
        };
        let q = problem.decode(&sol.x).q0;
        let mut x = sol.x.clone();
        x.rows_mut(0, 3).fill(0.0);
        let rms_nt = problem.inlier_rms(&sol.x);
        Stage {
            q,
            x,
            extras,
            window,
            rms_nt,
            solution: Some(sol),
        }
    }

    /// From a short-window fit, grow the window to the whole pass, doubling it while the fit
    /// stays at the noise level and taking shorter steps (down to ×1.2) where it does not: a
    /// model error that a short window cannot pin down may need the intermediate data. With
    /// `give_up`, stop when even the shortest step leaves the noise level: that start has lost
    /// the motion.
    fn grow(&self, mut stage: Stage, give_up: bool) -> Stage {
        let pass = self.pass;
        let mut factor: f64 = GROWTH_FACTOR;
        while stage.window < pass.len() {
            let mut window = ((stage.window as f64 * factor) as usize)
                .max(stage.window + 1)
                .min(pass.len());
            // A last step that would leave a short remainder takes the whole pass at once: a
            // fit over 90 % of the pass costs as much as the whole and teaches little more.
            if window as f64 >= WHOLE_PASS_FRACTION * pass.len() as f64 {
                window = pass.len();
            }
            let next = self.attempt(&stage, window);
            let ok = next.solution.is_some() && next.rms_nt <= ON_MOTION_SIGMA * self.noise_nt;
            // Shorter steps only while the start may still be on the motion; a start carried to
            // the end regardless takes plain doublings.
            if !ok && give_up && factor > MIN_GROWTH_FACTOR {
                factor = factor.sqrt();
                continue;
            }
            factor = GROWTH_FACTOR;
            if next.solution.is_none() {
                stage.rms_nt = f64::INFINITY;
                return stage;
            }
            stage = next;
            if give_up && !ok {
                break;
            }
        }
        stage
    }

    /// Keeps an extra only where the pass observes it: its posterior σ well inside the prior.
    /// Returns the reference attitude, the parameters, the extras kept and how the last robust
    /// fit over the whole pass ended.
    fn keep_observable_extras(&self, best: Stage) -> Result<Chosen> {
        let pass = self.pass;
        let Stage {
            q: mut q_ref,
            mut x,
            mut extras,
            window,
            solution,
            ..
        } = best;
        let whole = solution.filter(|_| window == pass.len());
        let mut full_fit = whole.as_ref().map(|s| (s.termination, s.iterations));
        // The growth's last linearisation is at this very point: the first decision on the
        // extras uses it instead of linearising again.
        let mut last_normal: Option<Normal> = whole.map(|s| s.normal);
        // The problem over the whole pass, robust while the extras are decided.
        let full = |q_ref: Quat, extras: Extras| self.batch(q_ref, pass.len(), extras);
        for _ in 0..EXTRAS_ROUNDS {
            if extras.count() == 0 {
                break;
            }
            let mut problem = full(q_ref, extras);
            let normal = match last_normal.take() {
                Some(n) => n,
                None => problem.linearize(&x)?,
            };
            let dof = (normal.residuals as f64 - problem.n_params() as f64).max(1.0);
            let cov = covariance(&normal.jtj, normal.cost / dof);
            let sd = |i: usize| {
                cov.as_ref()
                    .map_or(f64::INFINITY, |c| c[(i, i)].max(0.0).sqrt())
            };
            let observed = |prior: f64| OBSERVABLE_PRIOR_FRACTION * prior;
            let mut keep = extras;
            keep.residual_dipole &=
                (9..extras.inertia_at()).all(|i| sd(i) < observed(DIPOLE_PRIOR_AM2));
            keep.inertia &=
                (extras.inertia_at()..extras.scale_at()).all(|i| sd(i) < observed(INERTIA_PRIOR));
            keep.inertia_scale &=
                extras.has_scale() && sd(extras.scale_at()) < observed(INERTIA_PRIOR);
            keep.coupling &= (extras.coupling_at()..extras.mag_scale_at())
                .all(|i| sd(i) < observed(COUPLING_PRIOR_NT_PER_AM2));
            keep.mag_scale &= (extras.mag_scale_at()..extras.steps_at())
                .all(|i| sd(i) < observed(MAG_SCALE_PRIOR));
            if keep == extras {
                break;
            }
            x = resize_extras(&x, extras, keep);
            extras = keep;
            let mut problem = full(q_ref, extras);
            let sol = solve(&mut problem, x.clone(), &FIT_SETTINGS)?;
            full_fit = Some((sol.termination, sol.iterations));
            q_ref = problem.decode(&sol.x).q0;
            x = sol.x.clone();
            x.rows_mut(0, 3).fill(0.0);
        }
        Ok((q_ref, x, extras, full_fit))
    }
}

/// The rate starts, best first, and the gyro bias where the differences give it.
type RateStarts = (Vec<Vector3<f64>>, Option<Vector3<f64>>);

/// Initial rates, best first: with a gyro, `Ω ≈ ω_gyro − Δω` where `B × Δω = B × ω_gyro − Ḃ` is
/// solved over the pass; and `ω` from `Ḃ_B = B_B × ω` over the first samples (where the field
/// turns far between samples the gyro's bias from the same differences can be the worse of the
/// two, so both are starts); without a gyro start, the field's start moved by ± one step along
/// the early field's direction, which differences cannot see (a search over that component).
/// The gyro bias, where the differences give it.
fn rate_guess(pass: &Pass, bias: &Vector3<f64>, j_kgm2: &Matrix3<f64>) -> Option<RateStarts> {
    let b = |k: usize| pass.mag_nt[k].map(|m| m - bias);
    let n = pass.len();
    let mut ata = Matrix3::zeros();
    let mut atz = Vector3::zeros();
    let mut early_ata = Matrix3::zeros();
    let mut early_atz = Vector3::zeros();
    let mut used_early = 0;
    let mut used_gyro = 0;
    let mut used_total = 0;
    for k in 1..n.saturating_sub(1) {
        let (Some(b0), Some(b1), Some(b2)) = (b(k - 1), b(k), b(k + 1)) else {
            continue;
        };
        let dt = pass.t_s[k + 1] - pass.t_s[k - 1];
        let turn = turn_deg(&b0, &b2);
        if dt > MAX_DIFFERENCE_SPAN_S && turn > MAX_DIFFERENCE_TURN_DEG {
            continue;
        }
        let half = (turn / 2.0).to_radians();
        let chord = if half > 1e-6 { half / half.sin() } else { 1.0 };
        let bdot = (b2 - b0) / dt * chord;
        let bx = skew(&b1);
        used_total += 1;
        if let Some(g) = pass.gyro_dps[k] {
            let rhs = bx * g.map(f64::to_radians) - bdot;
            ata += bx.transpose() * bx;
            atz += bx.transpose() * rhs;
            used_gyro += 1;
        }
        if used_early < EARLY_RATE_SAMPLES {
            early_ata += bx.transpose() * bx;
            early_atz += bx.transpose() * bdot;
            used_early += 1;
        }
    }
    let gyro_bias = pass
        .gyro_dps
        .iter()
        .any(Option::is_some)
        .then(|| ata.cholesky().map(|c| c.solve(&atz)))
        .flatten();
    let first_gyro = pass
        .gyro_dps
        .iter()
        .take(FIRST_GYRO_WITHIN_SAMPLES)
        .find_map(|g| *g)
        .map(|g| g.map(f64::to_radians));
    let with_gyro = first_gyro.and_then(|g0| Some(g0 - gyro_bias?));
    // Where the field turns too far between some samples for their differences, the gyro's
    // bias from the motion's invariants gives the next start.
    let gyro_readings = pass.gyro_dps.iter().filter(|g| g.is_some()).count();
    let from_invariants = first_gyro
        .filter(|_| (used_gyro as f64) < INVARIANTS_BELOW_DIFFERENCES * gyro_readings as f64)
        .and_then(|g0| Some(g0 - gyro_bias_from_invariants(pass, j_kgm2)?));
    let from_field = early_ata.cholesky().map(|c| c.solve(&early_atz));
    let gyro_start = with_gyro.is_some() || from_invariants.is_some();
    let mut rates: Vec<Vector3<f64>> = Vec::new();
    // Each start is a candidate only where it is another rate.
    for w in with_gyro
        .into_iter()
        .chain(from_invariants)
        .chain(from_field)
    {
        if rates.iter().all(|r| (r - w).norm() >= SAME_RATE_RAD_S) {
            rates.push(w);
        }
    }
    // Without a gyro, where the field turns too far between some samples for their differences,
    // a grid search over the rate gives the next starts.
    let field_readings = pass.mag_nt.iter().filter(|m| m.is_some()).count();
    if !gyro_start
        && (used_early < EARLY_RATE_SAMPLES
            || (used_total as f64) < INVARIANTS_BELOW_DIFFERENCES * field_readings as f64)
    {
        for w in super::rate_grid::rate_grid_starts(pass, bias, j_kgm2) {
            if rates.iter().all(|r| (r - w).norm() >= SAME_RATE_RAD_S) {
                rates.push(w);
            }
        }
    }
    // Differences see only the rate across the field: along the early field's mean direction
    // (the weakest direction of their normal matrix) the rate is a guess where no gyro gives
    // it. A search over that component gives the next starts, tried only where the ones before
    // lost the motion.
    if let Some(w) = from_field.filter(|_| !gyro_start) {
        let eig = early_ata.symmetric_eigen();
        let weak: Vector3<f64> = eig.eigenvectors.column(eig.eigenvalues.imin()).into();
        let step = (RATE_SEARCH_FRACTION * w.norm()).max(RATE_SEARCH_MIN_STEP_DPS.to_radians());
        for k in RATE_SEARCH_STEPS {
            rates.push(w + weak * (k * step));
        }
    }
    (!rates.is_empty()).then_some((rates, gyro_bias))
}

/// Below this ratio of the smallest to the largest eigenvalue of its normal matrix, a direction
/// of the gyro bias is not seen by the invariants (the axis of a near-axisymmetric body).
const INVARIANTS_WEAK_RATIO: f64 = 1e-2;
/// A body whose axial and transverse moments differ by less than this fraction does not
/// precess fast enough to give the axial rate.
const MIN_ASYMMETRY: f64 = 0.01;
/// The invariants give a gyro-bias start where differences are used at fewer than this fraction
/// of the gyro readings.
const INVARIANTS_BELOW_DIFFERENCES: f64 = 0.9;
/// The invariants need this many gyro readings.
const MIN_INVARIANT_READINGS: usize = 10;

/// The gyro bias `b` of a pass whose field turns too far between samples for differences, from
/// the invariants of the torque-free motion (Euler's equations, `J·Ω̇ = −Ω × J·Ω`): the kinetic
/// energy `ΩᵀJΩ` and the squared momentum `|JΩ|²` are constant, so with `Ω_k = ω_k − b`,
/// `ω_kᵀJω_k − 2(Jω_k)ᵀb = c₁` and `ω_kᵀJ²ω_k − 2(J²ω_k)ᵀb = c₂` are linear in `(b, c₁, c₂)`
/// (least squares over the readings, each law scaled to rad²/s²). Along the symmetry axis `e` of
/// a near-axisymmetric body (the weak direction of the normal matrix) both laws are blind: there
/// the transverse rate precesses about `e` at `λ = Ω_a·(J_a − J_t)/J_t` (Landau & Lifshitz,
/// Mechanics §33), so the median turn of the transverse readings between samples (which must be
/// below 180°) gives `Ω_a`, and `b_a = ⟨ω_a⟩ − Ω_a`. A start for the search, not an estimate:
/// torques and an inertia error bend both laws.
fn gyro_bias_from_invariants(pass: &Pass, j_kgm2: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let readings: Vec<(f64, Vector3<f64>)> = pass
        .t_s
        .iter()
        .zip(&pass.gyro_dps)
        .filter_map(|(t, g)| g.map(|g| (*t, g.map(f64::to_radians))))
        .collect();
    if readings.len() < MIN_INVARIANT_READINGS {
        return None;
    }
    let j_mean = j_kgm2.trace() / 3.0;
    let (j1, j2) = (j_kgm2 / j_mean, j_kgm2 * j_kgm2 / (j_mean * j_mean));
    let mut n = nalgebra::Matrix5::<f64>::zeros();
    let mut z = nalgebra::Vector5::<f64>::zeros();
    for (_, w) in &readings {
        for (law, jm) in [(3, &j1), (4, &j2)] {
            let g = 2.0 * jm * w;
            let mut row = nalgebra::Vector5::zeros();
            row.fixed_rows_mut::<3>(0).copy_from(&g);
            row[law] = 1.0;
            n += row * row.transpose();
            z += row * w.dot(&(jm * w));
        }
    }
    // The bias block once the two constants are eliminated (its Schur complement).
    let n_bb = n.fixed_view::<3, 3>(0, 0).into_owned();
    let n_bc = n.fixed_view::<3, 2>(0, 3).into_owned();
    let n_cc = n.fixed_view::<2, 2>(3, 3).into_owned();
    let n_cc_chol = n_cc.cholesky()?;
    let schur = n_bb - n_bc * n_cc_chol.solve(&n_bc.transpose());
    let z_b = z.fixed_rows::<3>(0) - n_bc * n_cc_chol.solve(&z.fixed_rows::<2>(3).into_owned());
    let eig = schur.symmetric_eigen();
    let (i_min, i_max) = (eig.eigenvalues.imin(), eig.eigenvalues.imax());
    let largest = eig.eigenvalues[i_max];
    if largest.is_nan() || largest <= 0.0 {
        return None;
    }
    // Solve in the eigenbasis, leaving out the directions the laws do not see.
    let mut b = Vector3::zeros();
    let mut weak = None;
    for i in 0..3 {
        let v: Vector3<f64> = eig.eigenvectors.column(i).into();
        let l = eig.eigenvalues[i];
        if l > INVARIANTS_WEAK_RATIO * largest {
            b += v * (v.dot(&z_b) / l);
        } else if i == i_min {
            weak = Some(v);
        } else {
            return None;
        }
    }
    if let Some(e) = weak {
        let j_a = e.dot(&(j_kgm2 * e));
        let j_t = (j_kgm2.trace() - j_a) / 2.0;
        if ((j_a - j_t) / j_t).abs() < MIN_ASYMMETRY {
            return None;
        }
        // The transverse rate's turn about e between consecutive readings.
        let mut rates = Vec::new();
        for p in readings.windows(2) {
            let ((t0, w0), (t1, w1)) = (p[0], p[1]);
            let (a, c) = (w0 - b, w1 - b);
            let (a, c) = (a - e * e.dot(&a), c - e * e.dot(&c));
            if a.norm() < 1e-6 || c.norm() < 1e-6 || t1 <= t0 {
                continue;
            }
            let turn = e.dot(&a.cross(&c)).atan2(a.dot(&c));
            rates.push(turn / (t1 - t0));
        }
        if rates.is_empty() {
            return None;
        }
        rates.sort_by(f64::total_cmp);
        let lambda = rates[rates.len() / 2];
        let omega_a = lambda * j_t / (j_a - j_t);
        let mean_a = readings.iter().map(|(_, w)| e.dot(w)).sum::<f64>() / readings.len() as f64;
        b += e * (mean_a - omega_a);
    }
    b.iter().all(|x| x.is_finite()).then_some(b)
}

/// The angle between two field vectors [deg].
fn turn_deg(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// Why [`rate_guess`] found no rate, in numbers: the samples' spacing and the field's turn
/// between them (median over the pass), against the limits of the differences.
fn rate_unobservable_reason(pass: &Pass, bias: &Vector3<f64>) -> String {
    let mut spacing = Vec::new();
    let mut turn = Vec::new();
    for k in 1..pass.len() {
        if let (Some(a), Some(b)) = (pass.mag_nt[k - 1], pass.mag_nt[k]) {
            spacing.push(pass.t_s[k] - pass.t_s[k - 1]);
            turn.push(turn_deg(&(a - bias), &(b - bias)));
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let (dt, th) = (median(spacing), median(turn));
    if th < 0.5 {
        format!("the field direction does not change between samples (~{th:.2}° per sample, {dt:.0} s apart): the body does not turn")
    } else {
        format!(
            "samples {dt:.0} s apart while the field turns ~{th:.0}° per sample: the rate cannot be started from the field's differences (at most {MAX_DIFFERENCE_TURN_DEG:.0}° across two samples){}",
            if pass.gyro_dps.iter().any(Option::is_some) {
                ", and the gyro's bias cannot be told from them"
            } else {
                ", and there is no gyro"
            }
        )
    }
}

/// A first inertia estimate from the gyro, for where the inertia joins the search (see
/// [`inertia_guess_torqued`] and [`inertia_guess_free`]). Near-axisymmetric nominal inertias
/// need it: there a 10 % error in the transverse ratio changes the motion's character within
/// minutes, and the search from `p = 0` can settle in the wrong basin.
fn inertia_guess(
    pass: &Pass,
    model: &InertiaModel,
    gyro_bias_rad_s: &Vector3<f64>,
    mag_bias_nt: &Vector3<f64>,
    with_scale: bool,
) -> Option<[f64; 6]> {
    if with_scale {
        inertia_guess_torqued(pass, model, gyro_bias_rad_s, mag_bias_nt)
    } else {
        inertia_guess_free(pass, model, gyro_bias_rad_s)
    }
}

/// The inertia parameters of the normal equations of a guess, or None where the guess failed.
fn solve_guess(
    ata: nalgebra::DMatrix<f64>,
    atb: nalgebra::DVector<f64>,
    used: usize,
) -> Option<[f64; 6]> {
    if used < MIN_INERTIA_GUESS_SAMPLES {
        return None;
    }
    let p = ata.cholesky()?.solve(&atb);
    let mut out = [0.0; 6];
    for (i, v) in p.iter().enumerate() {
        // Far outside the prior is a failed guess, not an inertia.
        if !(v.is_finite() && v.abs() < INERTIA_GUESS_LIMIT_SIGMA * INERTIA_PRIOR) {
            return None;
        }
        out[i] = *v;
    }
    Some(out)
}

/// The inertia guess of a pass where the torquers act: Euler's equations integrated over a window, `J·(Ω(t_b) − Ω(t_a)) = ∫ (m×B − Ω×(J·Ω)) dt`, are linear in
/// the shape (and, with a dipole, scale) parameters `p` of `J(p)`, so the sum of their squared
/// residuals over the pass is minimised by one linear solve. `Ω = ω_gyro − Δω`; the window ends
/// are means over ±5 samples, and the right-hand side is averaged over the same shifts, so both
/// sides see the same smoothing: under a torque that turns with the body (a tumbling satellite
/// under B-dot-like control) a smoothed `Ω̇` set against the instantaneous torque would be
/// attenuated, and the inertia's scale with it. The torque on each sample interval is the dipole
/// commanded at its start (`dipole_Am2` of that row) across the mean of the two field readings.
/// Near-axisymmetric nominal inertias need the guess: there a 10 % error in the transverse ratio
/// changes the motion's character within minutes, and the search from `p = 0` can settle in the
/// wrong basin.
fn inertia_guess_torqued(
    pass: &Pass,
    model: &InertiaModel,
    gyro_bias_rad_s: &Vector3<f64>,
    mag_bias_nt: &Vector3<f64>,
) -> Option<[f64; 6]> {
    let with_scale = true;
    let n = pass.len();
    let half = INERTIA_GUESS_END_HALF_WIDTH_SAMPLES;
    if n < 4 * half + INERTIA_GUESS_SPAN_SAMPLES {
        return None;
    }
    let omega: Vec<Option<Vector3<f64>>> = pass
        .gyro_dps
        .iter()
        .map(|g| g.map(|g| g.map(f64::to_radians) - gyro_bias_rad_s))
        .collect();
    let cols = if with_scale { 6 } else { 5 };
    // Per sample interval j = [t_j, t_j+1]: the torque impulse and, for the nominal inertia and
    // each basis matrix E, the gyroscopic impulse Ω×(E·Ω)·dt; prefix sums of all of them (None
    // once an interval lacks a reading, so that a window over it is skipped).
    let mats: Vec<Matrix3<f64>> = std::iter::once(model.nominal)
        .chain(model.basis.iter().take(cols).copied())
        .collect();
    let m = mats.len();
    let mut prefix: Vec<Option<Vec<Vector3<f64>>>> = Vec::with_capacity(n);
    prefix.push(Some(vec![Vector3::zeros(); m + 1]));
    for j in 0..n - 1 {
        let dt = pass.t_s[j + 1] - pass.t_s[j];
        let step = match (omega[j], omega[j + 1], pass.mag_nt[j], pass.mag_nt[j + 1]) {
            (Some(w0), Some(w1), Some(b0), Some(b1)) if dt <= MAX_SAMPLE_SPACING_S => {
                let w = (w0 + w1) / 2.0;
                let b_t = ((b0 + b1) / 2.0 - mag_bias_nt) * 1e-9;
                let mut v = Vec::with_capacity(m + 1);
                v.push(pass.dipole_am2[j].cross(&b_t) * dt);
                v.extend(mats.iter().map(|e| w.cross(&(e * w)) * dt));
                Some(v)
            }
            _ => None,
        };
        let next = match (&prefix[j], step) {
            (Some(p), Some(v)) => Some(p.iter().zip(&v).map(|(a, b)| a + b).collect()),
            _ => None,
        };
        prefix.push(next);
    }
    // Sum over [a, b] of each impulse (None where an interval in between lacks readings).
    let between = |a: usize, b: usize| -> Option<Vec<Vector3<f64>>> {
        let (pa, pb) = (prefix[a].as_ref()?, prefix[b].as_ref()?);
        Some(pb.iter().zip(pa).map(|(x, y)| x - y).collect())
    };
    let mut ata = nalgebra::DMatrix::<f64>::zeros(cols, cols);
    let mut atb = nalgebra::DVector::<f64>::zeros(cols);
    let mut used = 0;
    // The two ends' means do not share a sample, so that the noise of ΔΩ is σ²·2/(2h+1) per
    // axis, uncorrelated between axes.
    let span = INERTIA_GUESS_SPAN_SAMPLES.max(2 * half + 1);
    let d_omega_var = gyro_noise_rad_s(&omega).powi(2) * 2.0 / (2 * half + 1) as f64;
    'windows: for a in (half..n.saturating_sub(span + half)).step_by(INERTIA_GUESS_STRIDE_SAMPLES) {
        let b = a + span;
        // Ω(t_b) − Ω(t_a), each end the mean over ±half samples, and the impulses averaged
        // over the same shifts.
        let mut d_omega = Vector3::zeros();
        let mut impulse = vec![Vector3::zeros(); m + 1];
        for o in 0..=2 * half {
            let (aa, bb) = (a + o - half, b + o - half);
            let (Some(wa), Some(wb)) = (omega[aa], omega[bb]) else {
                continue 'windows;
            };
            let Some(v) = between(aa, bb) else {
                continue 'windows;
            };
            d_omega += wb - wa;
            for (acc, x) in impulse.iter_mut().zip(&v) {
                *acc += x;
            }
        }
        let k = (2 * half + 1) as f64;
        d_omega /= k;
        for x in impulse.iter_mut() {
            *x /= k;
        }
        // J(p)·ΔΩ + Σ Ω×(J(p)·Ω)·dt − Σ m×B·dt = 0, J(p) = J₀ + Σ p_c·E_c.
        let e0 = mats[0] * d_omega + impulse[1] - impulse[0];
        let g = nalgebra::DMatrix::<f64>::from_fn(3, cols, |r, c| {
            (mats[c + 1] * d_omega + impulse[c + 2])[r]
        });
        ata += g.transpose() * &g;
        atb -= g.transpose() * nalgebra::DVector::from_column_slice(e0.as_slice());
        used += 1;
    }
    if used < MIN_INERTIA_GUESS_SAMPLES {
        return None;
    }
    // Errors in variables: the gyro noise in ΔΩ sits in the regressor as well as in the
    // residual, which would pull the estimate (the scale most) towards zero. Its expected part,
    // `E[(E_c·n)ᵀ(E_d·n)] = σ²·tr(E_cᵀE_d)` and `E[(E_c·n)ᵀ(J₀·n)] = σ²·tr(E_cᵀJ₀)`, is
    // taken out of the normal equations (corrected least squares).
    for c in 0..cols {
        for d in 0..cols {
            ata[(c, d)] -=
                used as f64 * d_omega_var * (mats[c + 1].transpose() * mats[d + 1]).trace();
        }
        atb[c] += used as f64 * d_omega_var * (mats[c + 1].transpose() * mats[0]).trace();
    }
    solve_guess(ata, atb, used)
}

/// The inertia guess of a pass without torquers: Euler's equations `J·Ω̇ + Ω×(J·Ω) = 0` are
/// linear in the shape parameters `p` of `J(p)`, so `Σ_k |J(p)·Ω̇_k + Ω_k×(J(p)·Ω_k)|²` is
/// minimised by one linear solve. `Ω = ω_gyro − Δω` smoothed over ±5 s, `Ω̇` by central
/// differences over ±5 s. (The scale is not observable here, and the shapes do not suffer the
/// errors in variables that [`inertia_guess_torqued`] corrects for: it is validated over the
/// model-error runs as it stands.)
fn inertia_guess_free(
    pass: &Pass,
    model: &InertiaModel,
    gyro_bias_rad_s: &Vector3<f64>,
) -> Option<[f64; 6]> {
    let omega: Vec<Option<Vector3<f64>>> = pass
        .gyro_dps
        .iter()
        .map(|g| g.map(|g| g.map(f64::to_radians) - gyro_bias_rad_s))
        .collect();
    let n = pass.len();
    // The half width and the stride in samples from their spans in seconds at the pass's
    // median spacing (at 1 Hz: ±5 samples, every 3rd); a window whose samples are on average
    // more than 1.25× the median apart spans a gap.
    let dt = median_spacing_s(pass);
    let half = ((SMOOTHING_HALF_WIDTH_SAMPLES as f64 / dt).round() as usize).max(1);
    let stride = ((INERTIA_GUESS_STRIDE_SAMPLES as f64 / dt).round() as usize).max(1);
    let max_span_s = MAX_SAMPLE_SPACING_S * half as f64 * dt;
    let smooth = |k: usize| -> Option<Vector3<f64>> {
        let (a, b) = (k.checked_sub(half)?, k + half);
        if b >= n || pass.t_s[b] - pass.t_s[a] > max_span_s {
            return None;
        }
        let mut sum = Vector3::zeros();
        for w in &omega[a..=b] {
            sum += (*w)?;
        }
        Some(sum / (2 * half + 1) as f64)
    };
    let cols = 5;
    let mut ata = nalgebra::DMatrix::<f64>::zeros(cols, cols);
    let mut atb = nalgebra::DVector::<f64>::zeros(cols);
    let mut used = 0;
    let j0 = model.nominal;
    for k in (2 * half..n.saturating_sub(2 * half)).step_by(stride) {
        let (Some(w0), Some(wm), Some(wp)) = (smooth(k), smooth(k - half), smooth(k + half)) else {
            continue;
        };
        let wdot = (wp - wm) / (pass.t_s[k + half] - pass.t_s[k - half]);
        let e0 = j0 * wdot + w0.cross(&(j0 * w0));
        let g = nalgebra::DMatrix::<f64>::from_fn(3, cols, |r, c| {
            let e = &model.basis[c];
            (e * wdot + w0.cross(&(e * w0)))[r]
        });
        ata += g.transpose() * &g;
        atb -= g.transpose() * nalgebra::DVector::from_column_slice(e0.as_slice());
        used += 1;
    }
    solve_guess(ata, atb, used)
}

/// The median spacing of the samples [s] (1 for fewer than two).
fn median_spacing_s(pass: &Pass) -> f64 {
    let mut d: Vec<f64> = pass.t_s.windows(2).map(|w| w[1] - w[0]).collect();
    if d.is_empty() {
        return 1.0;
    }
    d.sort_by(f64::total_cmp);
    d[d.len() / 2].max(1e-3)
}

/// White noise of the gyro per axis from its second differences, `σ² = ⟨(ω_k+1 − 2ω_k + ω_k−1)²⟩/6`
/// (the motion's own curvature at 1 Hz is far below it) [rad/s].
fn gyro_noise_rad_s(omega: &[Option<Vector3<f64>>]) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for w in omega.windows(3) {
        if let (Some(a), Some(b), Some(c)) = (w[0], w[1], w[2]) {
            sum += (c - 2.0 * b + a).norm_squared() / 3.0;
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        (sum / n as f64 / 6.0).sqrt()
    }
}

/// Attitudes that map the first measured field direction onto the model one, spread over the
/// free angle about it.
fn attitude_starts(pass: &Pass, bias: &Vector3<f64>, count: usize) -> Option<Vec<Quat>> {
    let k = pass.mag_nt.iter().position(Option::is_some)?;
    let b_body = (pass.mag_nt[k]? - bias).normalize();
    let b_orb = pass.samples[k].b_orb_nt.normalize();
    // A_align·b_orb = b_body: the rotation of b_orb onto b_body, written as an attitude matrix.
    let axis = b_orb.cross(&b_body);
    let angle = axis.norm().atan2(b_orb.dot(&b_body));
    let rot = nalgebra::Rotation3::new(if axis.norm() > 1e-12 {
        axis.normalize() * angle
    } else {
        Vector3::zeros()
    });
    let align = *rot.matrix();
    Some(
        (0..count)
            .map(|i| {
                let psi = std::f64::consts::TAU * i as f64 / count as f64;
                let spin = nalgebra::Rotation3::new(b_body * psi);
                crate::attitude::quat_from_matrix(&(spin.matrix() * align))
            })
            .collect(),
    )
}
