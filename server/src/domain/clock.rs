//! A pass's times against what they are compared with: the on-board clock against the
//! reception times (the offset that corrects the samples, and whether it held still over the
//! pass), and the pass start against the epoch of the TLE its orbit comes from.
//!
//! SiriusSat's on-board clock was not synchronised in 2018 (the SatNOGS frames of observation
//! 219992 read 2018-06-07 when they were received on 2018-08-22, `docs/siriussat-beacons.md`
//! §5). Where frames carry both an on-board time and a reception time, the offset is the median
//! over the frames of (reception − on-board), and the samples are timed on-board + offset.
use crate::domain::{RuleError, RuleResult};

/// Largest spread of (reception − on-board) over a pass, about its median [s], for which the
/// offset is taken as constant. The on-board times are whole seconds (up to 1 s below the true
/// time), a frame takes up to about 1 s on air at 1200 bd, and a receiver stamps it after
/// decoding (a second or two of software and network latency): deviations of up to about
/// 4 s about the median are expected of a constant offset, a drifting or reset clock goes
/// beyond. The reconstruction of a pass beyond it is refused.
pub const MAX_CLOCK_SPREAD_S: f64 = 5.0;

/// A TLE whose epoch is further than this from the pass start draws a warning [days].
pub const MAX_TLE_AGE_DAYS: f64 = 7.0;

/// The on-board clock's offset over a pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockOffset {
    /// Median over the frames of (reception − on-board) [s]: added to the on-board times.
    pub offset_s: f64,
    /// Largest |(reception − on-board) − offset_s| over the frames [s].
    pub spread_s: f64,
    /// Frames that carried both times.
    pub frames: usize,
    /// [`MAX_CLOCK_SPREAD_S`]: above it the offset is not constant and no run is queued.
    pub max_spread_s: f64,
}

impl ClockOffset {
    /// From the stored columns (all three present, or none).
    pub fn stored(
        offset_s: Option<f64>,
        spread_s: Option<f64>,
        frames: Option<i64>,
    ) -> Option<Self> {
        Some(Self {
            offset_s: offset_s?,
            spread_s: spread_s?,
            frames: usize::try_from(frames?).unwrap_or(0),
            max_spread_s: MAX_CLOCK_SPREAD_S,
        })
    }

    /// Whether the offset held within [`MAX_CLOCK_SPREAD_S`] over the pass.
    pub fn is_constant(&self) -> bool {
        self.spread_s <= MAX_CLOCK_SPREAD_S
    }

    /// The warning of a pass whose offset is not constant.
    pub fn warning(&self) -> Option<String> {
        (!self.is_constant()).then(|| {
            format!(
                "the on-board clock is not steady over the pass: (reception − on-board) spreads {:.1} s about its median {} over {} frames, more than {MAX_CLOCK_SPREAD_S} s; the sample times are not trustworthy, so the pass is not reconstructed",
                self.spread_s,
                offset_text(self.offset_s),
                self.frames
            )
        })
    }
}

/// `6589427.0 s (76.27 days)`: seconds, and days when the offset is a day or more.
fn offset_text(offset_s: f64) -> String {
    if offset_s.abs() >= 86_400.0 {
        format!("{offset_s:.1} s ({:.2} days)", offset_s / 86_400.0)
    } else {
        format!("{offset_s:.1} s")
    }
}

/// The offset and spread of (reception − on-board) differences [s], one per frame that carries
/// both times; `None` without any. The median of an even count is the mean of the middle two.
/// The spread is the largest absolute deviation from the median, not a robust one: a clock
/// reset or a jump within the pass moves only the frames after it, which a median absolute
/// deviation would not see while it mis-times their samples.
pub fn estimate(differences_s: &[f64]) -> Option<ClockOffset> {
    let mut d: Vec<f64> = differences_s
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    let n = d.len();
    let median = if n % 2 == 1 {
        d[n / 2]
    } else {
        (d[n / 2 - 1] + d[n / 2]) / 2.0
    };
    let spread = d.iter().map(|x| (x - median).abs()).fold(0.0, f64::max);
    Some(ClockOffset {
        offset_s: median,
        spread_s: spread,
        frames: n,
        max_spread_s: MAX_CLOCK_SPREAD_S,
    })
}

/// 422 naming the clock when the pass's on-board clock offset is not constant: its samples
/// are mis-timed by up to the spread, so a reconstruction against the orbit and the IGRF at
/// those times would be wrong. A pass without an offset (no reception times) passes.
pub fn check_run(pass_id: i64, clock: Option<&ClockOffset>) -> RuleResult<()> {
    match clock {
        Some(c) if !c.is_constant() => Err(RuleError::invalid(format!(
            "pass {pass_id} is not reconstructed: its on-board clock is not steady, (reception − on-board) spreads {:.1} s about its median {} over {} frames, more than {MAX_CLOCK_SPREAD_S} s",
            c.spread_s,
            offset_text(c.offset_s),
            c.frames
        ))
        .field("clock")),
        _ => Ok(()),
    }
}

/// Days from the TLE's epoch to the pass start (positive when the TLE is older).
pub fn tle_age_days(
    pass_start: &chrono::DateTime<chrono::Utc>,
    epoch: &chrono::DateTime<chrono::Utc>,
) -> f64 {
    (*pass_start - *epoch).num_milliseconds() as f64 / 86_400_000.0
}

/// The warning of a pass whose TLE epoch is more than [`MAX_TLE_AGE_DAYS`] from its start.
pub fn tle_warning(tle_id: i64, age_days: f64) -> Option<String> {
    (age_days.abs() > MAX_TLE_AGE_DAYS).then(|| {
        let side = if age_days >= 0.0 { "before" } else { "after" };
        format!(
            "TLE {tle_id}'s epoch is {:.1} days {side} the pass start, more than {MAX_TLE_AGE_DAYS} days: the orbit, and the field along it, may be off; upload a TLE nearer the pass",
            age_days.abs()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        let c = estimate(&[10.0, 4.0, 12.0, 6.0]).unwrap();
        assert_eq!(c.offset_s, 8.0);
        assert_eq!(c.spread_s, 4.0);
        assert_eq!(c.frames, 4);
        let c = estimate(&[3.0, 1.0, 2.0]).unwrap();
        assert_eq!((c.offset_s, c.spread_s, c.frames), (2.0, 1.0, 3));
    }

    #[test]
    fn a_single_frame_gives_its_own_offset_and_no_spread() {
        let c = estimate(&[6_589_427.0]).unwrap();
        assert_eq!((c.offset_s, c.spread_s, c.frames), (6_589_427.0, 0.0, 1));
        assert!(c.is_constant());
        assert!(c.warning().is_none());
        assert!(check_run(1, Some(&c)).is_ok());
        assert_eq!(estimate(&[]), None);
        assert_eq!(estimate(&[f64::NAN]), None);
    }

    #[test]
    fn an_outlier_leaves_the_offset_and_shows_in_the_spread() {
        // Nine frames within a second of 100 s, one 30 s late (a clock jump or a bad stamp).
        let mut d = vec![100.0, 100.5, 99.5, 100.0, 101.0, 100.0, 99.0, 100.0, 100.5];
        let steady = estimate(&d).unwrap();
        assert_eq!(steady.offset_s, 100.0);
        assert_eq!(steady.spread_s, 1.0);
        assert!(steady.is_constant());
        d.push(130.0);
        let c = estimate(&d).unwrap();
        assert_eq!(c.offset_s, 100.0, "the median does not follow the outlier");
        assert_eq!(c.spread_s, 30.0);
        assert!(!c.is_constant());
        assert!(c.warning().unwrap().contains("on-board clock"));
        let e = check_run(7, Some(&c)).unwrap_err();
        assert_eq!(e.kind, crate::domain::RuleKind::Invalid);
        assert_eq!(e.0.field.as_deref(), Some("clock"));
        assert!(e.0.detail.contains("pass 7") && e.0.detail.contains("clock"));
    }

    #[test]
    fn the_threshold_takes_resolution_and_latency_but_not_drift() {
        // Whole on-board seconds and 0–3 s of reception latency: steady.
        let d: Vec<f64> = (0..100).map(|k| 50.0 + f64::from(k % 4) + 0.3).collect();
        assert!(estimate(&d).unwrap().is_constant());
        // A clock 0.1 % fast over a 3-hour pass drifts 10.8 s: not steady.
        let d: Vec<f64> = (0..=108).map(|k| 50.0 + f64::from(k) * 0.1).collect();
        let c = estimate(&d).unwrap();
        assert!((c.spread_s - 5.4).abs() < 1e-9, "{c:?}");
        assert!(!c.is_constant());
        assert!(
            check_run(1, None).is_ok(),
            "no reception times: nothing to check"
        );
    }

    #[test]
    fn a_tle_more_than_a_week_from_the_pass_is_warned_of() {
        let t = |s: &str| estimator::time::parse_utc(s).unwrap();
        let age = tle_age_days(&t("2019-11-02T12:00:00Z"), &t("2019-10-24T12:00:00Z"));
        assert!((age - 9.0).abs() < 1e-12);
        assert!(tle_warning(3, age).unwrap().contains("9.0 days before"));
        assert!(tle_warning(3, -8.5).unwrap().contains("8.5 days after"));
        assert_eq!(tle_warning(3, 7.0), None);
        assert_eq!(tle_warning(3, -0.2), None);
    }
}
