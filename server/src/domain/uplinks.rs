//! Uplinks: the limits a satellite sets, the gate a run must pass before its estimates may go up,
//! the state machine (draft → approved → sent, or cancelled), and the download formats.
use super::roles::Role;
use super::runs::{stored_report, RunStatus};
use crate::domain::{RuleError, RuleResult};
use crate::radio::package::Fields;
use estimator::pipeline::Mode;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// What an uplink must respect for a satellite (`limits` of the satellite; these defaults
/// otherwise).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    #[serde(
        default = "default_max_mag_bias_sigma_nt",
        rename = "max_mag_bias_sigma_nT"
    )]
    pub max_mag_bias_sigma_nt: f64,
    #[serde(default = "default_max_gyro_bias_sigma_dps")]
    pub max_gyro_bias_sigma_dps: f64,
    #[serde(default = "default_max_k_omega")]
    pub max_k_omega: f64,
    #[serde(default = "default_max_k_a")]
    pub max_k_a: f64,
    #[serde(default = "default_max_mag_bias_nt", rename = "max_mag_bias_nT")]
    pub max_mag_bias_nt: f64,
    #[serde(default = "default_max_gyro_bias_dps")]
    pub max_gyro_bias_dps: f64,
}
/// The defaults of [`Limits`]' members (also those of the API's document of them).
pub fn default_max_mag_bias_sigma_nt() -> f64 {
    100.0
}
pub fn default_max_gyro_bias_sigma_dps() -> f64 {
    0.05
}
pub fn default_max_k_omega() -> f64 {
    1e6
}
pub fn default_max_k_a() -> f64 {
    1e4
}
pub fn default_max_mag_bias_nt() -> f64 {
    2e4
}
pub fn default_max_gyro_bias_dps() -> f64 {
    20.0
}
impl Default for Limits {
    fn default() -> Self {
        serde_json::from_str("{}").expect("defaults")
    }
}

/// Default validity window of a package [h].
pub const DEFAULT_VALID_HOURS: f64 = 24.0;
/// Longest validity window of a package [h] (30 days).
pub const MAX_VALID_HOURS: f64 = 24.0 * 30.0;

/// Where an uplink is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum UplinkState {
    Draft,
    Approved,
    Sent,
    Cancelled,
}

impl UplinkState {
    pub fn as_str(self) -> &'static str {
        match self {
            UplinkState::Draft => "draft",
            UplinkState::Approved => "approved",
            UplinkState::Sent => "sent",
            UplinkState::Cancelled => "cancelled",
        }
    }

    /// Whether the package may be downloaded for sending: approved, not yet sent (a sent
    /// package is not sent twice) nor cancelled.
    pub fn downloadable(self) -> bool {
        matches!(self, UplinkState::Approved)
    }
}

impl std::fmt::Display for UplinkState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The moves between states. There is no other: an action that is not one of these is refused
/// where it is parsed, never taken for another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    Approve,
    Send,
    Cancel,
}

impl Transition {
    /// The action's name in URLs and in the audit log (`uplink.approve`, `uplink.sent`, …).
    pub fn action(self) -> &'static str {
        match self {
            Transition::Approve => "approve",
            Transition::Send => "sent",
            Transition::Cancel => "cancel",
        }
    }

    /// The action of a name, or an error naming the known ones.
    pub fn parse(action: &str) -> RuleResult<Self> {
        [Transition::Approve, Transition::Send, Transition::Cancel]
            .into_iter()
            .find(|t| t.action() == action)
            .ok_or_else(|| {
                RuleError::not_found(&format!("uplink action `{action}` (approve, sent, cancel)"))
            })
    }

    /// The least role that may take it.
    pub fn role(self) -> Role {
        match self {
            Transition::Approve => Role::Approver,
            Transition::Send | Transition::Cancel => Role::Operator,
        }
    }

    /// The states it leaves from.
    pub fn from(self) -> &'static [UplinkState] {
        match self {
            Transition::Approve => &[UplinkState::Draft],
            Transition::Send => &[UplinkState::Approved],
            Transition::Cancel => &[UplinkState::Draft, UplinkState::Approved],
        }
    }

    /// The state it leads to.
    pub fn to(self) -> UplinkState {
        match self {
            Transition::Approve => UplinkState::Approved,
            Transition::Send => UplinkState::Sent,
            Transition::Cancel => UplinkState::Cancelled,
        }
    }

    /// The state after taking it from `state`, or 409 saying which states it needs.
    pub fn apply(self, id: i64, state: UplinkState) -> RuleResult<UplinkState> {
        if self.from().contains(&state) {
            return Ok(self.to());
        }
        let needs: Vec<&str> = self.from().iter().map(|s| s.as_str()).collect();
        Err(RuleError::conflict(format!(
            "uplink {id} is {state}; `{}` needs it {}",
            self.action(),
            needs.join(" or ")
        )))
    }

    /// Refuses to approve or mark sent a package past its `valid_until` (409): it could never
    /// be downloaded, and marked sent it would become the on-board record (F13). A cancel is
    /// always allowed.
    pub fn check_validity(self, id: i64, fields: &Fields, now_unix_s: i64) -> RuleResult<()> {
        if self == Transition::Cancel || !expired(fields, now_unix_s) {
            return Ok(());
        }
        let verb = match self {
            Transition::Approve => "approved",
            _ => "marked sent",
        };
        Err(RuleError::conflict(format!(
            "uplink {id} expired at {} (valid_until) and cannot be {verb}: cancel it and build a new package",
            utc(fields.valid_until_unix_s)
        )))
    }
}

/// Whether a package is past its `valid_until` at `now_unix_s`.
pub fn expired(fields: &Fields, now_unix_s: i64) -> bool {
    i64::from(fields.valid_until_unix_s) < now_unix_s
}

/// An account that may be held by the same person as another: the account itself (`depth` 0),
/// its creator (1), its creator's creator (2), and so on up to a root made on the host.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Holder {
    pub id: i64,
    pub name: String,
    pub depth: i64,
}

/// The two-person rule (docs/security.md, "Two-person rule"). Whoever created an account held
/// its enrolment code and may have spent it, so an account's possible holders are itself and
/// every account up its creation chain (`author` and `approver`, as recorded in
/// `user_lineage`). A package is approved only by an account none of whose possible holders
/// may hold the author's: the two chains are disjoint. Every account descends from one root
/// (made on the host by `magops token create`), so an author needs an approver under another
/// root. A chain that is not recorded refuses (403).
pub fn two_person(id: i64, author: &[Holder], approver: &[Holder]) -> RuleResult<()> {
    let me = |chain: &[Holder]| chain.iter().find(|h| h.depth == 0).cloned();
    let (Some(a), Some(p)) = (me(author), me(approver)) else {
        return Err(RuleError::forbidden(format!(
            "two-person rule: the creation chain of uplink {id}'s author or approver is not recorded, so nobody can tell them apart"
        )));
    };
    // The nearest account both chains hold (any shared one refuses; the nearest explains best).
    let shared = approver
        .iter()
        .filter_map(|h| {
            let other = author.iter().find(|x| x.id == h.id)?;
            Some((h.depth + other.depth, h))
        })
        .min_by_key(|(d, h)| (*d, h.id))
        .map(|(_, h)| h);
    let Some(shared) = shared else {
        return Ok(());
    };
    let root = author
        .iter()
        .max_by_key(|h| h.depth)
        .map_or(a.name.as_str(), |h| h.name.as_str());
    let why = if a.id == p.id {
        format!("{} built uplink {id} and cannot approve it", p.name)
    } else if shared.id == a.id {
        format!(
            "{} was created, directly or through other accounts, by {}, who built uplink {id} and may hold both accounts",
            p.name, a.name
        )
    } else if shared.id == p.id {
        format!(
            "{} created, directly or through other accounts, the account {} that built uplink {id}, and may hold both",
            p.name, a.name
        )
    } else {
        format!(
            "{} and {}, who built uplink {id}, both descend from {}, who may hold both accounts",
            p.name, a.name, shared.name
        )
    };
    Err(RuleError::forbidden(format!(
        "two-person rule: {why}; it needs an approver who descends from another root account than {root} (roots are made on the host with `magops token create`)"
    )))
}

/// Whether `role` may approve the package now, with the reason when not: the checks of
/// [`crate::app::uplinks::transition`] for an approval, in its order, so that the dashboard offers
/// the button exactly when the approval would be taken.
pub fn may_approve(
    id: i64,
    role: Role,
    state: UplinkState,
    fields: &Fields,
    now_unix_s: i64,
    author: &[Holder],
    approver: &[Holder],
) -> RuleResult<()> {
    if role < Transition::Approve.role() {
        return Err(RuleError::forbidden(format!(
            "approving needs the approver role; this account is {}",
            role.as_str()
        )));
    }
    two_person(id, author, approver)?;
    Transition::Approve.apply(id, state)?;
    Transition::Approve.check_validity(id, fields, now_unix_s)
}

/// The bytes a download gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DownloadFormat {
    /// The package.
    Raw,
    /// The AX.25 frame with FCS.
    Ax25,
    /// The KISS frame for a TNC (the default).
    Kiss,
    /// The package as hex text.
    Hex,
}

impl DownloadFormat {
    pub const ALL: [DownloadFormat; 4] = [
        DownloadFormat::Raw,
        DownloadFormat::Ax25,
        DownloadFormat::Kiss,
        DownloadFormat::Hex,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            DownloadFormat::Raw => "raw",
            DownloadFormat::Ax25 => "ax25",
            DownloadFormat::Kiss => "kiss",
            DownloadFormat::Hex => "hex",
        }
    }

    /// The format of `?format=` (KISS when absent), or 400 naming the known ones.
    pub fn parse(format: Option<&str>) -> RuleResult<Self> {
        let Some(f) = format else {
            return Ok(DownloadFormat::Kiss);
        };
        Self::ALL
            .into_iter()
            .find(|d| d.as_str() == f)
            .ok_or_else(|| {
                RuleError::malformed(format!("unknown format `{f}` (raw, ax25, kiss, hex)"))
                    .field("format")
            })
    }

    /// Content type and file extension.
    pub fn media(self) -> (&'static str, &'static str) {
        match self {
            DownloadFormat::Raw => ("application/octet-stream", "bin"),
            DownloadFormat::Ax25 => ("application/octet-stream", "ax25"),
            DownloadFormat::Kiss => ("application/octet-stream", "kiss"),
            DownloadFormat::Hex => ("text/plain; charset=utf-8", "hex"),
        }
    }
}

fn utc(unix: u32) -> String {
    chrono::DateTime::from_timestamp(i64::from(unix), 0)
        .map(|t| estimator::time::format_utc(&t))
        .unwrap_or_default()
}

/// The fields in physical units, for people.
pub fn physical(f: &Fields) -> Value {
    json!({
        "version": f.version, "norad_id": f.norad_id, "sequence": f.sequence,
        "created_utc": utc(f.created_unix_s), "valid_from_utc": utc(f.valid_from_unix_s), "valid_until_utc": utc(f.valid_until_unix_s),
        "k_omega": f.k_omega, "k_a": f.k_a,
        "mag_bias_nT": f.mag_bias_nt, "gyro_bias_dps": f.gyro_bias_mdps.map(|v| f64::from(v) / 1000.0),
    })
}

/// The estimates a run may send up, once it passed the gate.
#[derive(Debug, Clone)]
pub struct Estimates {
    /// Which estimate gives the magnetometer bias (the batch's, the filter's after a step, or
    /// the calibration's for a calibration-only run).
    pub bias_source: String,
    pub mag_bias_nt: [f64; 3],
    pub mag_bias_sigma_nt: [f64; 3],
    pub gyro_bias_dps: [f64; 3],
    /// 0 where the gyro bias is the one already on board (a calibration-only run changes none).
    pub gyro_bias_sigma_dps: [f64; 3],
    /// `run`, or `on_board` (the last sent package's, kept unchanged).
    pub gyro_source: &'static str,
    /// How a drifting bias was carried from its epoch to `valid_from`, where it was.
    pub drift_note: Option<String>,
}

/// The gyro bias on board: the one in the newest on-board record's fields
/// (`physical`'s `gyro_bias_dps`), if any.
pub fn onboard_gyro_bias(fields_json: Option<&str>) -> Option<[f64; 3]> {
    let v: Value = serde_json::from_str(fields_json?).ok()?;
    let g = v.get("gyro_bias_dps")?.as_array()?;
    let mut out = [0.0; 3];
    for (o, x) in out.iter_mut().zip(g) {
        *o = x.as_f64()?;
    }
    (g.len() == 3).then_some(out)
}

/// The reasons a run's result gives not to send its estimates (the estimator's `uplink` gate,
/// docs/result.md), or the estimates it may send. A calibration-only run gives no gyro bias:
/// its package keeps the one on board (`onboard_gyro_dps`), and without one it is refused.
pub fn gate(
    run_id: i64,
    status: RunStatus,
    result: Option<&Value>,
    onboard_gyro_dps: Option<[f64; 3]>,
    valid_from_unix_s: i64,
) -> RuleResult<Estimates> {
    let refuse = |detail: String| RuleError::invalid(detail).field("run_id");
    if status != RunStatus::Succeeded {
        return Err(refuse(format!("run {run_id} is {status}, not succeeded")));
    }
    let result = result.ok_or_else(|| RuleError::corrupt("succeeded run without result"))?;
    // The gate: the estimates must agree, no bias step may be fresh, and the model must
    // explain the data; the estimator says which of these fail (docs/result.md, `uplink`).
    let report = stored_report(run_id, result)?;
    if let Some(batch) = report.batch.as_ref().filter(|b| !b.converged) {
        return Err(refuse(format!(
            "run {run_id} did not converge ({})",
            batch.termination
        )));
    }
    let refusals = report.uplink.refusals.clone();
    if !refusals.is_empty() {
        let detail = format!(
            "run {run_id} cannot give an uplink: {}",
            refusals.join("; ")
        );
        return Err(refuse(detail).reasons(refusals));
    }
    // A σ that was not a finite number does not deserialize (`null`): `stored_report` refused
    // it above, so every σ here is a number the limits can judge.
    let (gyro_bias_dps, gyro_bias_sigma_dps, gyro_source) =
        match (report.gyro_bias_dps, report.gyro_bias_sigma_dps) {
            (Some(g), Some(s)) => (g, s, "run"),
            _ if report.mode == Mode::CalibrationOnly => match onboard_gyro_dps {
                Some(g) => (g, [0.0; 3], "on_board"),
                None => {
                    return Err(RuleError::invalid(format!(
                        "run {run_id} is calibration-only and gives no gyro bias, and no package sent to this satellite says which is on board: draft the first package from a full run"
                    ))
                    .field("gyro_bias_dps"))
                }
            },
            _ => {
                return Err(RuleError::invalid(
                    "the run could not observe the gyro bias (no gyro data)",
                )
                .field("gyro_bias_dps"))
            }
        };
    let (mag_bias_nt, mag_bias_sigma_nt, drift_note) =
        carry_drift(&report.uplink, valid_from_unix_s);
    Ok(Estimates {
        bias_source: report.uplink.source,
        mag_bias_nt,
        mag_bias_sigma_nt,
        gyro_bias_dps,
        gyro_bias_sigma_dps,
        gyro_source,
        drift_note,
    })
}

/// A drifting bias (`uplink.epoch_utc` with `drift_nT_per_h`) carried to `valid_from`:
/// `ΔB(t) = ΔB(t₀) + r·(t − t₀)` with `σ(t)² = σ(t₀)² + (σ_r·(t − t₀))²`, so that the σ limit
/// refuses a bias the drift has made too uncertain. A bias without a drift is the one given.
pub fn carry_drift(
    u: &estimator::pipeline::UplinkBias,
    valid_from_unix_s: i64,
) -> ([f64; 3], [f64; 3], Option<String>) {
    let (Some(epoch), Some(r), Some(rs)) = (
        u.epoch_utc.as_deref(),
        u.drift_nt_per_h,
        u.drift_sigma_nt_per_h,
    ) else {
        return (u.mag_bias_nt, u.mag_bias_sigma_nt, None);
    };
    let Ok(t0) = estimator::time::parse_utc(epoch) else {
        return (u.mag_bias_nt, u.mag_bias_sigma_nt, None);
    };
    let hours = (valid_from_unix_s - t0.timestamp()) as f64 / 3600.0;
    let b = std::array::from_fn(|i| u.mag_bias_nt[i] + r[i] * hours);
    let s = std::array::from_fn(|i| u.mag_bias_sigma_nt[i].hypot(rs[i] * hours));
    let note = format!(
        "the bias drifts by ({:.0}, {:.0}, {:.0}) ± ({:.0}, {:.0}, {:.0}) nT/h and was carried {hours:.1} h from the pass's end ({epoch}) to valid_from",
        r[0], r[1], r[2], rs[0], rs[1], rs[2]
    );
    (b, s, Some(note))
}

/// `v ≤ max`, false for a NaN: a check written with it fails closed.
fn within(v: f64, max: f64) -> bool {
    v <= max
}

impl Estimates {
    /// Refuses estimates outside the satellite's limits (or NaN), naming the axis.
    pub fn check(&self, limits: &Limits) -> RuleResult<()> {
        for (i, axis) in ["x", "y", "z"].into_iter().enumerate() {
            let (b, bs) = (self.mag_bias_nt[i], self.mag_bias_sigma_nt[i]);
            let (g, gs) = (self.gyro_bias_dps[i], self.gyro_bias_sigma_dps[i]);
            let mag = || format!("mag_bias_{axis}_nT");
            let gyro = || format!("gyro_bias_{axis}_dps");
            if !within(bs, limits.max_mag_bias_sigma_nt) {
                let why = self
                    .drift_note
                    .as_ref()
                    .map_or(String::new(), |n| format!(": {n}"));
                return Err(RuleError::invalid(format!(
                    "magnetometer bias σ on {axis} is {bs:.1} nT, above the satellite's limit of {} nT{why}",
                    limits.max_mag_bias_sigma_nt
                ))
                .field(mag()));
            }
            if !within(gs, limits.max_gyro_bias_sigma_dps) {
                return Err(RuleError::invalid(format!(
                    "gyro bias σ on {axis} is {gs:.4} deg/s, above the satellite's limit of {} deg/s",
                    limits.max_gyro_bias_sigma_dps
                ))
                .field(gyro()));
            }
            if !within(b.abs(), limits.max_mag_bias_nt) {
                return Err(RuleError::invalid(format!(
                    "magnetometer bias on {axis} is {b:.0} nT, outside ±{} nT",
                    limits.max_mag_bias_nt
                ))
                .field(mag()));
            }
            if !within(g.abs(), limits.max_gyro_bias_dps) {
                return Err(RuleError::invalid(format!(
                    "gyro bias on {axis} is {g:.3} deg/s, outside ±{} deg/s",
                    limits.max_gyro_bias_dps
                ))
                .field(gyro()));
            }
        }
        Ok(())
    }
}

/// Refuses gains outside the satellite's bounds.
pub fn check_gains(k_omega: f64, k_a: f64, limits: &Limits) -> RuleResult<()> {
    for (field, v, max) in [
        ("k_omega", k_omega, limits.max_k_omega),
        ("k_a", k_a, limits.max_k_a),
    ] {
        if !(v.is_finite() && v >= 0.0 && v <= max) {
            return Err(RuleError::invalid(format!(
                "`{field}` = {v} is outside the satellite's bounds 0..{max}"
            ))
            .field(field));
        }
    }
    Ok(())
}

/// The validity window [h]: the default when absent, else in (0, 720].
pub fn valid_hours(hours: Option<f64>) -> RuleResult<f64> {
    let hours = hours.unwrap_or(DEFAULT_VALID_HOURS);
    if !(hours.is_finite() && hours > 0.0 && hours <= MAX_VALID_HOURS) {
        return Err(RuleError::invalid("`valid_hours` must be in (0, 720]").field("valid_hours"));
    }
    Ok(hours)
}

/// A satellite's limits as stored: the defaults when none were given; stored limits that no
/// longer parse are an error (fail closed), not the permissive defaults.
pub fn stored_limits(text: Option<&str>) -> RuleResult<Limits> {
    match text {
        None => Ok(Limits::default()),
        Some(t) => serde_json::from_str(t).map_err(RuleError::corrupt),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_transition_is_explicit_and_unknown_ones_are_refused() {
        assert_eq!(
            Transition::Approve.apply(1, UplinkState::Draft).unwrap(),
            UplinkState::Approved
        );
        assert_eq!(
            Transition::Send.apply(1, UplinkState::Approved).unwrap(),
            UplinkState::Sent
        );
        assert_eq!(
            Transition::Cancel.apply(1, UplinkState::Approved).unwrap(),
            UplinkState::Cancelled
        );
        assert_eq!(
            Transition::Send
                .apply(1, UplinkState::Draft)
                .unwrap_err()
                .kind,
            crate::domain::RuleKind::Conflict
        );
        assert_eq!(
            Transition::Cancel
                .apply(1, UplinkState::Sent)
                .unwrap_err()
                .kind,
            crate::domain::RuleKind::Conflict
        );
        // A typo is an error, never a cancel.
        for typo in ["aprove", ""] {
            let e = Transition::parse(typo).unwrap_err();
            assert_eq!(e.kind, crate::domain::RuleKind::NotFound, "{typo}");
            assert_eq!(
                e.detail,
                format!("uplink action `{typo}` (approve, sent, cancel) does not exist")
            );
        }
        assert_eq!(Transition::parse("sent").unwrap(), Transition::Send);
        // Only an approved package downloads: not a draft, and never again once sent or
        // cancelled.
        for (state, downloads) in [
            (UplinkState::Draft, false),
            (UplinkState::Approved, true),
            (UplinkState::Sent, false),
            (UplinkState::Cancelled, false),
        ] {
            assert_eq!(state.downloadable(), downloads, "{state}");
        }
    }

    /// Each limit holds at its value and refuses just above it (or NaN), on every axis, naming
    /// the axis; a bias bound holds for both signs. Gains and the window likewise.
    #[test]
    fn every_limit_holds_at_its_value_and_refuses_just_past_it() {
        let limits = Limits::default();
        let at = |slot: usize, axis: usize, v: f64| {
            let mut e = Estimates {
                bias_source: "batch".into(),
                mag_bias_nt: [0.0; 3],
                mag_bias_sigma_nt: [0.0; 3],
                gyro_bias_dps: [0.0; 3],
                gyro_bias_sigma_dps: [0.0; 3],
                gyro_source: "run",
                drift_note: None,
            };
            let target = match slot {
                0 => &mut e.mag_bias_sigma_nt,
                1 => &mut e.gyro_bias_sigma_dps,
                2 => &mut e.mag_bias_nt,
                _ => &mut e.gyro_bias_dps,
            };
            target[axis] = v;
            e.check(&limits)
        };
        let bounds = [
            (limits.max_mag_bias_sigma_nt, "mag_bias", "nT"),
            (limits.max_gyro_bias_sigma_dps, "gyro_bias", "dps"),
            (limits.max_mag_bias_nt, "mag_bias", "nT"),
            (limits.max_gyro_bias_dps, "gyro_bias", "dps"),
        ];
        for (slot, (max, name, unit)) in bounds.into_iter().enumerate() {
            for (axis, a) in ["x", "y", "z"].into_iter().enumerate() {
                let field = format!("{name}_{a}_{unit}");
                assert!(at(slot, axis, max).is_ok(), "{field} at its limit {max}");
                let mut past = vec![max * (1.0 + 1e-12), f64::NAN];
                if slot >= 2 {
                    assert!(at(slot, axis, -max).is_ok(), "{field} at −{max}");
                    past.push(-max * (1.0 + 1e-12));
                }
                for v in past {
                    let e = at(slot, axis, v).expect_err(&format!("{field} = {v}"));
                    assert_eq!(e.kind, crate::domain::RuleKind::Invalid);
                    assert_eq!(e.field.as_deref(), Some(field.as_str()), "{v}");
                }
            }
        }
        for (kw, ka, field) in [
            (limits.max_k_omega * (1.0 + 1e-12), 1.0, "k_omega"),
            (-1e-9, 1.0, "k_omega"),
            (f64::NAN, 1.0, "k_omega"),
            (1.0, limits.max_k_a * (1.0 + 1e-12), "k_a"),
            (1.0, -1e-9, "k_a"),
            (1.0, f64::INFINITY, "k_a"),
        ] {
            let e = check_gains(kw, ka, &limits).expect_err(field);
            assert_eq!(e.field.as_deref(), Some(field), "{kw} {ka}");
        }
        assert!(check_gains(limits.max_k_omega, limits.max_k_a, &limits).is_ok());
        assert!(check_gains(0.0, 0.0, &limits).is_ok());
        assert_eq!(valid_hours(None).unwrap(), DEFAULT_VALID_HOURS);
        assert_eq!(valid_hours(Some(MAX_VALID_HOURS)).unwrap(), MAX_VALID_HOURS);
        for h in [0.0, -1.0, MAX_VALID_HOURS * (1.0 + 1e-12), f64::NAN] {
            let e = valid_hours(Some(h)).expect_err("hours");
            assert_eq!(e.field.as_deref(), Some("valid_hours"), "{h}");
        }
    }

    /// Chains as `user_lineage` records them: (id, name) from the account up to its root.
    fn chain(links: &[(i64, &str)]) -> Vec<Holder> {
        links
            .iter()
            .enumerate()
            .map(|(d, (id, name))| Holder {
                id: *id,
                name: (*name).into(),
                depth: d as i64,
            })
            .collect()
    }

    /// Every shape one person could use refuses (the old rule let the reverse and the chained
    /// puppet through); accounts under two roots pass; an unrecorded chain refuses.
    #[test]
    fn the_two_person_rule_refuses_every_chain_one_person_may_hold() {
        let admin = chain(&[(1, "admin")]);
        let puppet = chain(&[(2, "puppet"), (1, "admin")]);
        let m2 = chain(&[(4, "m2"), (3, "m1"), (1, "admin")]);
        let m3 = chain(&[(8, "m3"), (3, "m1"), (1, "admin")]);
        let sibling = chain(&[(5, "sib"), (1, "admin")]);
        let other_root = chain(&[(6, "root2")]);
        let under_other = chain(&[(7, "ann"), (6, "root2")]);
        for (author, approver, says) in [
            (&admin, &admin, "admin built uplink 9 and cannot approve it"),
            (
                &admin,
                &puppet,
                "puppet was created, directly or through other accounts, by admin",
            ),
            (
                &puppet,
                &admin,
                "admin created, directly or through other accounts, the account puppet",
            ),
            (
                &admin,
                &m2,
                "m2 was created, directly or through other accounts, by admin",
            ),
            (
                &sibling,
                &puppet,
                "puppet and sib, who built uplink 9, both descend from admin",
            ),
            (
                &m2,
                &sibling,
                "sib and m2, who built uplink 9, both descend from admin",
            ),
            // Two accounts in both chains: the nearer (m1, depths 1 + 1) is named, not the
            // root (2 + 2) whose id is lower.
            (
                &m2,
                &m3,
                "m3 and m2, who built uplink 9, both descend from m1,",
            ),
        ] {
            let e = two_person(9, author, approver).expect_err(says);
            assert_eq!(e.kind, crate::domain::RuleKind::Forbidden);
            assert!(e.detail.contains(says), "{}", e.detail);
            assert!(
                e.detail.contains("another root account than admin"),
                "{}",
                e.detail
            );
        }
        for (author, approver) in [
            (&admin, &other_root),
            (&puppet, &under_other),
            (&under_other, &m2),
            (&other_root, &sibling),
        ] {
            assert!(two_person(9, author, approver).is_ok());
        }
        let e = two_person(9, &[], &other_root).unwrap_err();
        assert!(e.detail.contains("not recorded"), "{}", e.detail);
    }

    /// Approving and marking sent stop at `valid_until`; cancelling does not; the verdict for
    /// the dashboard names the first reason, in the order the approval checks them.
    #[test]
    fn an_expired_package_is_neither_approved_nor_sent_and_the_verdict_says_why() {
        let f = Fields::new(&crate::radio::package::Physical {
            norad_id: 43595,
            sequence: 1,
            created_unix_s: 1000,
            valid_from_unix_s: 1000,
            valid_until_unix_s: 2000,
            k_omega: 1.0,
            k_a: 1.0,
            mag_bias_nt: [0.0; 3],
            gyro_bias_dps: [0.0; 3],
        })
        .unwrap();
        for t in [Transition::Approve, Transition::Send, Transition::Cancel] {
            assert!(
                t.check_validity(1, &f, 2000).is_ok(),
                "{t:?} at valid_until"
            );
        }
        for (t, verb) in [
            (Transition::Approve, "cannot be approved:"),
            (Transition::Send, "cannot be marked sent:"),
        ] {
            let e = t.check_validity(1, &f, 2001).unwrap_err();
            assert_eq!(e.kind, crate::domain::RuleKind::Conflict);
            assert!(
                e.detail.contains("expired at") && e.detail.contains(verb),
                "{}",
                e.detail
            );
        }
        assert!(Transition::Cancel.check_validity(1, &f, 2001).is_ok());
        let (a, p) = (chain(&[(1, "a")]), chain(&[(2, "p")]));
        let verdict = |role, state, now| may_approve(1, role, state, &f, now, &a, &p);
        assert!(verdict(Role::Approver, UplinkState::Draft, 2000).is_ok());
        assert!(verdict(Role::Admin, UplinkState::Draft, 2000).is_ok());
        let why = |role, state, now| verdict(role, state, now).unwrap_err().0.detail;
        assert!(why(Role::Operator, UplinkState::Draft, 2000).contains("approver role"));
        assert!(why(Role::Approver, UplinkState::Approved, 2000).contains("is approved"));
        assert!(why(Role::Approver, UplinkState::Draft, 2001).contains("expired"));
        let own = may_approve(1, Role::Admin, UplinkState::Draft, &f, 2000, &a, &a);
        assert!(own.unwrap_err().detail.contains("built uplink 1"));
    }

    #[test]
    fn a_missing_sigma_is_an_error_not_an_infinity() {
        // An infinite σ is stored as `null`: the typed read refuses it and asks for a rerun.
        let result = json!({
            "estimator_version": "0.1.0", "consistency": {},
            "uplink": {"source": "batch", "mag_bias_nT": [1.0, 2.0, 3.0], "mag_bias_sigma_nT": [null, 1.0, 1.0]},
        });
        let e = gate(7, RunStatus::Succeeded, Some(&result), None, 0).unwrap_err();
        assert_eq!(e.kind, crate::domain::RuleKind::Invalid);
        assert_eq!(e.field.as_deref(), Some("run_id"));
        assert!(
            e.detail.contains("run 7") && e.detail.ends_with("rerun it"),
            "{}",
            e.detail
        );
        let old = json!({"estimator_version": "0.0.9", "batch": {"converged": true}});
        let e = gate(8, RunStatus::Succeeded, Some(&old), None, 0).unwrap_err();
        assert_eq!(
            e.detail,
            "run 8 predates the consistency checks (0.0.9); rerun it"
        );
    }

    /// A drifting bias is carried to valid_from with a σ that grows with the drift's σ, and
    /// the σ limit then refuses it naming the drift; a bias without a drift is left as it is.
    #[test]
    fn a_drifting_bias_is_carried_to_valid_from_and_refused_when_too_uncertain() {
        let mut u: estimator::pipeline::UplinkBias = serde_json::from_value(json!({
            "source": "ekf_final", "mag_bias_nT": [1000.0, -500.0, 0.0],
            "mag_bias_sigma_nT": [30.0, 40.0, 50.0], "steps_in_last_10_min": [], "refusals": [],
            "epoch_utc": "2019-10-24T19:30:00Z", "drift_nT_per_h": [100.0, -50.0, 0.0],
            "drift_sigma_nT_per_h": [4.0, 3.0, 0.0]
        }))
        .unwrap();
        let epoch = estimator::time::parse_utc("2019-10-24T19:30:00Z")
            .unwrap()
            .timestamp();
        let (b, s, note) = carry_drift(&u, epoch + 10 * 3600);
        assert_eq!(b, [2000.0, -1000.0, 0.0]);
        assert!((s[0] - 50.0).abs() < 1e-9 && (s[1] - 50.0).abs() < 1e-9 && s[2] == 50.0);
        let note = note.unwrap();
        assert!(note.contains("carried 10.0 h"), "{note}");
        let mut e = Estimates {
            bias_source: "ekf_final".into(),
            mag_bias_nt: b,
            mag_bias_sigma_nt: s,
            gyro_bias_dps: [0.0; 3],
            gyro_bias_sigma_dps: [0.0; 3],
            gyro_source: "run",
            drift_note: Some(note),
        };
        assert!(e.check(&Limits::default()).is_ok());
        // Three days later the drift's σ alone is 288 nT on x: too uncertain to send.
        let (b, s, note) = carry_drift(&u, epoch + 72 * 3600);
        (e.mag_bias_nt, e.mag_bias_sigma_nt, e.drift_note) = (b, s, note);
        let err = e.check(&Limits::default()).unwrap_err();
        assert_eq!(err.field.as_deref(), Some("mag_bias_x_nT"));
        assert!(
            err.detail.contains("the bias drifts by (100, -50, 0)"),
            "{}",
            err.detail
        );
        u.epoch_utc = None;
        assert_eq!(carry_drift(&u, epoch + 72 * 3600).0, u.mag_bias_nt);
    }
}
