//! Satellites as the API accepts them, and the built-in presets.
use super::uplinks::Limits;
use crate::domain::{RuleError, RuleResult};
use estimator::orbit::Tle;
use estimator::pipeline::Satellite;
use serde::{Deserialize, Serialize};
use serde_json::Value;

/// A satellite as created: the keys of `SAT.json`.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct SatelliteIn {
    /// Not blank; no control characters.
    pub name: String,
    #[serde(default)]
    pub norad_id: Option<u64>,
    /// AX.25 callsign (1–6 letters or digits, optional -SSID 0–15).
    #[serde(default)]
    pub callsign: Option<String>,
    /// 3×3, symmetric positive definite [kg·m²].
    pub inertia_kgm2: [[f64; 3]; 3],
    #[serde(rename = "dipole_max_Am2")]
    pub dipole_max_am2: f64,
    #[serde(default = "default_mag_noise_nt", rename = "mag_noise_nT")]
    pub mag_noise_nt: f64,
    #[serde(default = "default_gyro_noise_dps")]
    pub gyro_noise_dps: f64,
    /// The gains on board, the baseline a reviewer compares a proposal against: set by an
    /// admin or by marking a package sent (an operator may leave them only as they are).
    #[serde(default)]
    pub gains: Option<Gains>,
    /// What uplink packages must respect (σ and value bounds); defaults when absent. Admin
    /// only, like the noise figures that the run gates scale with.
    #[serde(default)]
    pub limits: Option<Limits>,
}

/// The control gains on board (`CONVENTIONS.md`, Control): what design comparisons take as
/// the current state.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Gains {
    /// k_ω [A·m²·s/T].
    pub k_omega: f64,
    /// k_a [A·m²/T].
    pub k_a: f64,
}

impl Gains {
    /// Both finite and positive; 422 naming `gains.k_omega` or `gains.k_a` otherwise.
    pub fn validated(self) -> RuleResult<Self> {
        for (field, v) in [("gains.k_omega", self.k_omega), ("gains.k_a", self.k_a)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(RuleError::invalid(format!(
                    "`{field}` {v} is not a positive finite gain"
                ))
                .field(field));
            }
        }
        Ok(self)
    }

    /// Stored gains (JSON text), where they read as gains: a column written before gains were
    /// typed may hold anything, which no design ever took as a baseline.
    pub fn from_column(text: Option<&str>) -> Option<Self> {
        text.and_then(|g| serde_json::from_str::<Gains>(g).ok())
            .and_then(|g| g.validated().ok())
    }
}

/// A name as stored: trimmed, not blank, and without control characters (a line break in a
/// name would forge lines of the `KEY = value` exports and of logs): 422 naming `field`.
pub fn name_field(field: &str, name: &str) -> RuleResult<String> {
    let name = name.trim();
    if name.is_empty() {
        return Err(RuleError::invalid(format!("`{field}` is empty")).field(field));
    }
    // Cc (C0, DEL, C1) and the Unicode line and paragraph separators.
    if let Some(c) = name
        .chars()
        .find(|c| c.is_control() || matches!(c, '\u{2028}' | '\u{2029}'))
    {
        return Err(RuleError::invalid(format!(
            "`{field}` holds the control character U+{:04X}",
            c as u32
        ))
        .field(field));
    }
    Ok(name.to_string())
}

/// One change of an admin-only value: the field (`limits.max_k_omega`, `mag_noise_nT`, …)
/// with its old and new values as JSON text.
#[derive(Debug, Clone, PartialEq)]
pub struct GuardedChange {
    pub field: String,
    pub old: String,
    pub new: String,
}

impl std::fmt::Display for GuardedChange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {} → {}", self.field, self.old, self.new)
    }
}

/// The changes from `old` to `new` of what only an admin (or a sent package, for the gains)
/// may set: the uplink limits (compared as they take effect, defaults filled in), the noise
/// figures the run gates scale with (the model-fit gate is 1.5 × `mag_noise_nT`; the σ the
/// limits bound come from both), and the on-board gains.
pub fn guarded_changes(old: &SatelliteIn, new: &SatelliteIn) -> Vec<GuardedChange> {
    let mut out = Vec::new();
    let mut push = |field: String, a: Value, b: Value| {
        if a != b {
            out.push(GuardedChange {
                field,
                old: a.to_string(),
                new: b.to_string(),
            });
        }
    };
    let limits = |s: &SatelliteIn| {
        serde_json::to_value(s.limits.clone().unwrap_or_default()).unwrap_or(Value::Null)
    };
    let (a, b) = (limits(old), limits(new));
    if let (Value::Object(a), Value::Object(b)) = (&a, &b) {
        for (k, va) in a {
            let vb = b.get(k).cloned().unwrap_or(Value::Null);
            push(format!("limits.{k}"), va.clone(), vb);
        }
    }
    push(
        "mag_noise_nT".into(),
        old.mag_noise_nt.into(),
        new.mag_noise_nt.into(),
    );
    push(
        "gyro_noise_dps".into(),
        old.gyro_noise_dps.into(),
        new.gyro_noise_dps.into(),
    );
    let gains = |s: &SatelliteIn| serde_json::to_value(s.gains).unwrap_or(Value::Null);
    push("gains".into(), gains(old), gains(new));
    out
}

/// The top-level member a guarded change is made through (`limits.max_k_a` → `limits`): the
/// field a refusal names.
pub fn member_of(change: &GuardedChange) -> &str {
    change.field.split('.').next().unwrap_or(&change.field)
}

/// The defaults of [`SatelliteIn`]'s noise figures (also those of the API's document of it).
pub fn default_mag_noise_nt() -> f64 {
    Satellite::siriussat1().mag_noise_nt
}
pub fn default_gyro_noise_dps() -> f64 {
    Satellite::siriussat1().gyro_noise_dps
}

impl SatelliteIn {
    /// The estimator's view of the satellite (what runs are told).
    pub fn params(&self) -> Satellite {
        Satellite {
            name: Some(self.name.clone()),
            norad_id: self.norad_id,
            callsign: self.callsign.clone(),
            inertia_kgm2: self.inertia_kgm2,
            dipole_max_am2: self.dipole_max_am2,
            mag_noise_nt: self.mag_noise_nt,
            gyro_noise_dps: self.gyro_noise_dps,
        }
    }

    /// Checks the satellite and returns it cleaned: name trimmed, callsign normalised.
    pub fn validated(mut self) -> RuleResult<Self> {
        self.name = name_field("name", &self.name)?;
        self.callsign = super::callsign_field(self.callsign.take())?;
        self.gains = self.gains.map(Gains::validated).transpose()?;
        self.params().validate()?;
        Ok(self)
    }

    /// The same satellite with what only an admin sets at its defaults (no limits of its own,
    /// the default noise figures, no gains on board): what an operator may create.
    pub fn with_guarded_defaults(&self) -> Self {
        Self {
            mag_noise_nt: default_mag_noise_nt(),
            gyro_noise_dps: default_gyro_noise_dps(),
            gains: None,
            limits: None,
            ..self.clone()
        }
    }
}

/// The built-in presets: SiriusSat-1 and -2 (seed inertia, air-core magnetorquers) with their
/// TLEs of 2019-10-24.
pub fn preset(name: &str) -> Option<(SatelliteIn, &'static str)> {
    let base = |n: &str, norad: u64, call: &str| {
        let sat = Satellite::siriussat1();
        SatelliteIn {
            name: n.into(),
            norad_id: Some(norad),
            callsign: Some(call.into()),
            inertia_kgm2: sat.inertia_kgm2,
            dipole_max_am2: sat.dipole_max_am2,
            mag_noise_nt: sat.mag_noise_nt,
            gyro_noise_dps: sat.gyro_noise_dps,
            gains: None,
            limits: None,
        }
    };
    match name {
        "siriussat-1" => Some((base("SIRIUSSAT-1", 43595, "RS13S"), "SIRIUSSAT-1\n1 43595U 98067PG  19297.76289908 +.00016989 +00000-0 +18100-3 0  9999\n2 43595 051.6355 057.5809 0003042 242.1498 117.9189 15.64098836067869")),
        "siriussat-2" => Some((base("SIRIUSSAT-2", 43596, "RS14S"), "SIRIUSSAT-2\n1 43596U 98067PH  19297.87054907  .00021399  00000-0  22784-3 0  9995\n2 43596  51.6366  57.5993 0003498 241.4371 118.6272 15.63934802 67876")),
        _ => None,
    }
}

/// The preset names, for error messages.
pub const PRESETS: &str = "siriussat-1, siriussat-2";

/// Most elements one OMM upload may hold: a 32 MiB body of CelesTrak's elements (about
/// 400 bytes each) is some 80 000.
pub const MAX_OMM_ELEMENTS: usize = 100_000;

/// CelesTrak OMM JSON, one object or a list, read by streaming: each element is deserialised
/// straight into `sgp4::Elements` (a few hundred bytes) as the parser reaches it, so nothing
/// holds the body as a `serde_json::Value` tree (which took 17× the body, security review
/// F6), and the list stops at [`MAX_OMM_ELEMENTS`].
struct OmmElements(Vec<sgp4::Elements>);

/// Set when the list went past [`MAX_OMM_ELEMENTS`] (the error names it, not a JSON path).
struct TooMany;

impl<'de> serde::Deserialize<'de> for OmmElements {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Visit;
        impl<'de> serde::de::Visitor<'de> for Visit {
            type Value = OmmElements;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("an OMM object or a list of them")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(
                self,
                map: A,
            ) -> Result<Self::Value, A::Error> {
                let one = serde::Deserialize::deserialize(
                    serde::de::value::MapAccessDeserializer::new(map),
                )?;
                Ok(OmmElements(vec![one]))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Self::Value, A::Error> {
                let mut out = Vec::new();
                while let Some(e) = seq.next_element::<sgp4::Elements>()? {
                    if out.len() == MAX_OMM_ELEMENTS {
                        return Err(serde::de::Error::custom(TooMany));
                    }
                    out.push(e);
                }
                Ok(OmmElements(out))
            }
        }
        d.deserialize_any(Visit)
    }
}

impl std::fmt::Display for TooMany {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "more than {MAX_OMM_ELEMENTS} OMM elements in one upload: send them in parts"
        )
    }
}

/// The orbits of CelesTrak OMM JSON (one object or a list), each from its mean elements as
/// they are (`Tle::from_elements`: any catalogue number, full precision): 400 with line and
/// column for a syntax error, 422 naming the element and keyword that does not read
/// (`[3].MEAN_MOTION`), or `[100000]` past [`MAX_OMM_ELEMENTS`].
pub fn omm_orbits(bytes: &[u8]) -> RuleResult<Vec<Tle>> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let one = bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    let parsed: Result<OmmElements, _> = serde_path_to_error::deserialize(&mut de);
    let list = match parsed {
        Ok(l) => l.0,
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            if inner.is_syntax() || inner.is_eof() {
                return Err(RuleError::json(&inner));
            }
            let too_many = TooMany.to_string();
            if inner.to_string().starts_with(&too_many) {
                return Err(RuleError::invalid(too_many).field(format!("[{MAX_OMM_ELEMENTS}]")));
            }
            // One object: its keywords are those of element 0.
            let field = match (one, path.as_str()) {
                (true, ".") => "[0]".to_string(),
                (true, p) => format!("[0].{p}"),
                (false, p) => p.to_string(),
            };
            return Err(RuleError::invalid(format!("OMM {field}: {inner}")).field(field));
        }
    };
    de.end().map_err(|e| RuleError::json(&e))?;
    list.into_iter()
        .enumerate()
        .map(|(i, e)| {
            Tle::from_elements(e)
                .map_err(|e| RuleError::invalid(format!("OMM [{i}]: {e}")).field(format!("[{i}]")))
        })
        .collect()
}

/// Whether an element-set upload is XML (`application/xml`, `text/xml`, any `+xml` type, or a
/// body whose first character is `<`): CCSDS 502.0-B-3's NDM/XML OMM, which is answered 415
/// rather than read as TLE lines.
pub fn is_xml(content_type: Option<&str>, body: &[u8]) -> bool {
    let ct = content_type
        .and_then(|c| c.split(';').next())
        .map(|c| c.trim().to_ascii_lowercase())
        .unwrap_or_default();
    let first = body
        .strip_prefix(b"\xEF\xBB\xBF".as_slice())
        .unwrap_or(body)
        .iter()
        .find(|b| !b.is_ascii_whitespace());
    ct == "application/xml" || ct == "text/xml" || ct.ends_with("+xml") || first == Some(&b'<')
}

/// The 415 of an XML upload.
pub fn xml_refused() -> RuleError {
    RuleError::unsupported(
        "OMM XML (CCSDS 502.0-B-3 NDM/XML) is not read: send the OMM as JSON (CelesTrak's `FORMAT=json`, application/json) or TLE lines (text/plain)",
    )
    .field("body")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An OMM list past [`MAX_OMM_ELEMENTS`] is refused naming the first element too many, as
    /// soon as the parser reaches it; within the cap, an element that does not read is named by
    /// its index and keyword, and a single object as element 0.
    #[test]
    fn omm_lists_stop_at_their_cap_and_name_the_element() {
        let (_, tle) = preset("siriussat-1").unwrap();
        let t = Tle::parse(tle).unwrap();
        let e = sgp4::Elements::from_tle(t.name.clone(), t.line1.as_bytes(), t.line2.as_bytes())
            .unwrap();
        let one = serde_json::to_string(&e).unwrap();
        let mut body = String::with_capacity((one.len() + 1) * (MAX_OMM_ELEMENTS + 1));
        body.push('[');
        for i in 0..=MAX_OMM_ELEMENTS {
            if i > 0 {
                body.push(',');
            }
            body.push_str(&one);
        }
        body.push(']');
        let p = omm_orbits(body.as_bytes()).unwrap_err();
        assert_eq!(p.field.as_deref(), Some("[100000]"), "{p:?}");
        assert_eq!(
            omm_orbits(format!("[{one},{one}]").as_bytes())
                .unwrap()
                .len(),
            2
        );
        let broken = one.replace("\"MEAN_MOTION\":", "\"MEAN_MOTION\":\"fast\",\"x\":");
        let p = omm_orbits(format!("[{one},{broken}]").as_bytes()).unwrap_err();
        assert_eq!(p.field.as_deref(), Some("[1].MEAN_MOTION"), "{p:?}");
        let p = omm_orbits(broken.as_bytes()).unwrap_err();
        assert_eq!(p.field.as_deref(), Some("[0].MEAN_MOTION"), "{p:?}");
        let p = omm_orbits(b"[1, 2]").unwrap_err();
        assert_eq!(p.field.as_deref(), Some("[0]"), "{p:?}");
    }

    #[test]
    fn xml_is_told_by_its_type_or_its_first_character() {
        assert!(is_xml(Some("application/xml"), b"x"));
        assert!(is_xml(Some("text/xml; charset=utf-8"), b"x"));
        assert!(is_xml(Some("application/ndm+xml"), b"x"));
        assert!(is_xml(
            Some("text/plain"),
            b"\xEF\xBB\xBF  <?xml version=\"1.0\"?><ndm/>"
        ));
        assert!(is_xml(None, b"\n<omm/>"));
        assert!(!is_xml(Some("text/plain"), b"1 25544U"));
        assert!(!is_xml(Some("application/json"), b"[{}]"));
    }
}
