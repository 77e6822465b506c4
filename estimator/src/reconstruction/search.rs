//! The global search: starts for the rate, the inertia and the attitude, short-window fits from
//! every attitude start, the growth of the best ones' windows to the whole pass, and the
//! decision which extras the pass observes.
use super::inertia_guess::inertia_guess;
use super::model::{resize_extras, Extras, InertiaModel, Pass};
use super::problem::{
    fit_settings, Batch, COUPLING_PRIOR_NT_PER_AM2, DIPOLE_PRIOR_AM2, HUBER_K, INERTIA_PRIOR,
    MAG_SCALE_PRIOR,
};
use super::starts::{attitude_starts, rate_guess, rate_unobservable_reason};
use super::BatchOptions;
use crate::attitude::{Inertia, Quat};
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

/// One step of the window growth: the fit so far.
struct Stage {
    q: Quat,
    x: DVector<f64>,
    extras: Extras,
    window: usize,
    rms_nt: f64,
    solution: Option<Solution>,
}

/// How one round of the search ended: the best start that reached the end of the pass (at
/// the noise, or the best above it), and where none is at the noise, the furthest lost start
/// (not yet carried to the end).
struct Round {
    complete: Option<Stage>,
    lost: Option<Stage>,
}

/// Orders lost starts by how far they went: the longer window first, then the smaller residual.
fn further(a: &Stage, b: &Stage) -> std::cmp::Ordering {
    b.window.cmp(&a.window).then(a.rms_nt.total_cmp(&b.rms_nt))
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
    let inertia = search_inertia(pass, inertia, gyro_bias0, &bias0, options);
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
    // A third round, where both lost the motion, fits a first window of half the length with
    // the dipole: a tumble under a few mA·m² turns off its torque-free path as
    // `½·|m×B|/|J|·t²` (39° in 150 s at 3 mA·m² for SiriusSat), so halving the window quarters
    // what the first fit must follow. Gained a 30 s log of the bench (4 deg/s, no gyro).
    let rounds = if options.extras.residual_dipole { 3 } else { 1 };
    let round_list = [
        (first_extras[0], 1),
        (first_extras[1], 1),
        (first_extras[1], 2),
    ];
    let tries = round_list[..rounds]
        .iter()
        .flat_map(|e| rates.iter().map(move |w| (e.0, e.1, *w)));
    let mut found: Option<(Stage, Search)> = None;
    let mut short = Vec::new();
    let mut last_err = None;
    for (first_extras, divisor, omega0) in tries {
        let window = first_window(pass, options, &omega0);
        let s = Search {
            pass,
            inertia: &inertia,
            options,
            mask: &mask,
            steps_at: &steps_at,
            c0,
            noise_nt,
            first_window: (window / divisor)
                .max(FIRST_WINDOW_FLOOR_SAMPLES)
                .min(window),
            first_extras,
            omega0,
            bias0,
        };
        let Round { complete, lost } = s.best(&starts);
        match complete {
            Some(c) if c.rms_nt < ON_MOTION_SIGMA * noise_nt => {
                found = Some((c, s));
                break;
            }
            complete => short.push((complete, lost, s)),
        }
    }
    // No round reached the noise: the start that went furthest over all rounds (with the
    // smallest residual) is carried to the end regardless, against the best that reached the
    // end above the noise. A carry is a whole-pass fit of up to 40 iterations: done once, and
    // only once every round has been tried (the next round's rate often finds the motion at a
    // tenth of the cost).
    if found.is_none() {
        let mut complete: Option<Stage> = None;
        let mut lost: Option<(Stage, usize)> = None;
        for (i, (c, l, _)) in short.iter_mut().enumerate() {
            if let Some(c) = c.take() {
                if complete.as_ref().is_none_or(|b| c.rms_nt < b.rms_nt) {
                    complete = Some(c);
                }
            }
            if let Some(l) = l.take() {
                if lost.as_ref().is_none_or(|(b, _)| further(&l, b).is_lt()) {
                    lost = Some((l, i));
                }
            }
        }
        // Any round's search serves: they differ only in their first windows.
        let round = lost.as_ref().map_or(0, |(_, i)| *i);
        if let Some((_, _, s)) = short.into_iter().nth(round) {
            match s.finish_short(complete, lost.map(|(l, _)| l)) {
                Ok(stage) => found = Some((stage, s)),
                Err(e) => last_err = Some(e),
            }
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

/// The first window in time (1.5 turns, within [40 s, first_window s]), then in the samples
/// that fall in it, at least [`MIN_FIRST_WINDOW_SAMPLES`] of them however sparse the pass.
fn first_window(pass: &Pass, options: &BatchOptions, omega0: &Vector3<f64>) -> usize {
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
}

/// The inertia model of the search: the gyro's inertia estimate where there is one (the prior
/// of the inertia parameters is then centred on it), else the nominal.
fn search_inertia(
    pass: &Pass,
    inertia: InertiaModel,
    gyro_bias0: Option<Vector3<f64>>,
    bias0: &Vector3<f64>,
    options: &BatchOptions,
) -> InertiaModel {
    let p_guess = gyro_bias0
        .filter(|_| options.extras.inertia)
        .and_then(|b| inertia_guess(pass, &inertia, &b, bias0, options.extras.has_scale()))
        .unwrap_or([0.0; 6]);
    // The search runs on the gyro's inertia estimate where there is one (the prior of the
    // inertia parameters is then centred on it).
    if p_guess == [0.0; 6] {
        inertia
    } else {
        match Inertia::new(inertia.tensor(&p_guess)) {
            Ok(j) => InertiaModel::new(j.j_kgm2),
            Err(_) => inertia,
        }
    }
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
            cost_states: None,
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
        let sol = solve(&mut problem, x0, &fit_settings(self.noise_nt)).ok()?;
        let q0 = problem.decode(&sol.x).q0;
        let rms = problem.inlier_rms(&sol.x);
        let mut x = resize_extras(&sol.x, extras, Extras::default());
        x.rows_mut(0, 3).fill(0.0);
        Some((sol.normal.cost, q0, x, sol, rms))
    }

    /// Short-window fits from every start, ranked by cost, then the window grown from the best
    /// to the whole pass.
    fn best(&self, starts: &[Quat]) -> Round {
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
        if complete
            .as_ref()
            .is_some_and(|c| c.rms_nt < ON_MOTION_SIGMA * noise_nt)
        {
            return Round {
                complete,
                lost: None,
            };
        }
        lost.sort_by(further);
        Round {
            complete,
            lost: lost.into_iter().next(),
        }
    }

    /// Where no start reached the end at the noise level: the one that went furthest with the
    /// smallest residual carried to the end regardless, against the best that did reach it.
    fn finish_short(&self, complete: Option<Stage>, lost: Option<Stage>) -> Result<Stage> {
        let carried = lost.map(|s| self.grow(s, false));
        match (complete, carried) {
            (Some(c), Some(l)) if l.solution.is_some() && l.rms_nt < c.rms_nt => Ok(l),
            (Some(c), _) => Ok(c),
            (None, Some(l)) if l.solution.is_some() => Ok(l),
            _ => Err(Error::NotConverged {
                iterations: 0,
                rms_nt: f64::NAN,
                termination: "no start converged",
            }),
        }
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
            fit_settings(self.noise_nt)
        } else {
            // Intermediate windows only need to be near their minimum for the next to start.
            Settings {
                max_iterations: INTERMEDIATE_MAX_ITERATIONS,
                cost_tolerance: INTERMEDIATE_COST_TOLERANCE,
                ..fit_settings(self.noise_nt)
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
            let sol = solve(&mut problem, x.clone(), &fit_settings(self.noise_nt))?;
            full_fit = Some((sol.termination, sol.iterations));
            q_ref = problem.decode(&sol.x).q0;
            x = sol.x.clone();
            x.rows_mut(0, 3).fill(0.0);
        }
        Ok((q_ref, x, extras, full_fit))
    }
}
