//! The reconstructed attitude as a CCSDS Attitude Ephemeris Message (AEM), KVN, version 1.0
//! (CCSDS 504.0-B-1, *Attitude Data Messages*, Blue Book 2008, §4; the same keywords are in
//! 504.0-B-2 as AEM 2.0).
//!
//! Frames. The batch series holds `q` with `A(q)` orbital → body (`CONVENTIONS.md`: orbital
//! axes `e1 = e2 × e3`, `e2 = (r × v)/|r × v|`, `e3 = r/|r|`). Those are the RTN axes of
//! CCSDS/SANA (`R = r/|r|`, `N = (r × v)/|r × v|`, `T = N × R`) in the order T, N, R, so
//! `v_O = P·v_RTN` with `P = [[0,1,0],[0,0,1],[1,0,0]]`, and the message carries the
//! quaternion of `A(q)·P`, RTN → body: `REF_FRAME_A = RTN`, `REF_FRAME_B = SC_BODY_1`,
//! `ATTITUDE_DIR = A2B`. The quaternion is the one of 504.0-B-1 Annex F (scalar part
//! `QC = cos(φ/2)`, vector part `Q1..Q3`; its direction-cosine matrix maps A-frame components
//! to B-frame components), the same `A(q)` as `CONVENTIONS.md`, written scalar last
//! (`QUATERNION_TYPE = LAST`) with `QC ≥ 0`.
use estimator::attitude::{attitude_matrix, canonical, quat_from_matrix, Quat};
use nalgebra::Matrix3;
use std::fmt::Write;

/// What one message describes.
pub struct AemInput<'a> {
    /// `OBJECT_NAME`: the satellite's name.
    pub object_name: &'a str,
    /// `OBJECT_ID`: the NORAD catalogue number, or `UNKNOWN`.
    pub object_id: String,
    /// `CREATION_DATE` (UTC, RFC 3339).
    pub creation_utc: &'a str,
    /// Sample times (UTC, RFC 3339 with `Z`).
    pub times_utc: &'a [String],
    /// The batch quaternions, orbital → body, scalar last (`CONVENTIONS.md`).
    pub q_orbital_to_body: &'a [[f64; 4]],
    /// Extra `COMMENT` lines for the header (the run, the estimator version).
    pub comments: Vec<String>,
}

/// `P` with `v_O = P·v_RTN` (orbital axes are T, N, R).
fn rtn_to_orbital() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0)
}

/// The quaternion RTN → body of `q` (orbital → body): that of `A(q)·P`, sign with `q4 ≥ 0`.
pub fn rtn_to_body(q: &[f64; 4]) -> [f64; 4] {
    let a = attitude_matrix(&Quat::new(q[0], q[1], q[2], q[3]).normalize()) * rtn_to_orbital();
    let out = canonical(&quat_from_matrix(&a));
    [out.x, out.y, out.z, out.w]
}

/// A CCSDS epoch (`YYYY-MM-DDThh:mm:ss.sss`, UTC by `TIME_SYSTEM`) from RFC 3339 with `Z`.
fn epoch(t: &str) -> &str {
    t.strip_suffix('Z').unwrap_or(t)
}

/// A value as one KVN line can hold it: every control character (line breaks above all) and
/// Unicode line or paragraph separator becomes a space, so that no value (a satellite's name
/// as stored by an older version) can start a line of its own and forge a keyword.
pub fn one_line(v: &str) -> std::borrow::Cow<'_, str> {
    let bad = |c: char| c.is_control() || matches!(c, '\u{2028}' | '\u{2029}');
    if v.chars().any(bad) {
        v.chars()
            .map(|c| if bad(c) { ' ' } else { c })
            .collect::<String>()
            .into()
    } else {
        v.into()
    }
}

/// The message text (`None` without samples, or with times and quaternions of different
/// lengths). Every `KEY = value`, `COMMENT` and data line is written [`one_line`].
pub fn write(input: &AemInput<'_>) -> Option<String> {
    let n = input.times_utc.len();
    if n == 0 || input.q_orbital_to_body.len() != n {
        return None;
    }
    let mut s = String::new();
    let kv = |s: &mut String, k: &str, v: &str| {
        let _ = writeln!(s, "{k:<20} = {}", one_line(v));
    };
    kv(&mut s, "CCSDS_AEM_VERS", "1.0");
    for c in &input.comments {
        let _ = writeln!(s, "COMMENT {}", one_line(c));
    }
    kv(&mut s, "CREATION_DATE", epoch(input.creation_utc));
    kv(&mut s, "ORIGINATOR", "MAGOPS");
    s.push('\n');
    s.push_str("META_START\n");
    s.push_str("COMMENT Reconstructed attitude (batch fit) of MagOps. REF_FRAME_A RTN: R = r/|r|, N = (r x v)/|r x v|, T = N x R,\n");
    s.push_str("COMMENT from the TLE's SGP4 orbit (TEME); MagOps' orbital frame (T, N, R) permuted to (R, T, N).\n");
    s.push_str("COMMENT The quaternion rotates from REF_FRAME_A to REF_FRAME_B (its matrix maps RTN components to body components).\n");
    kv(&mut s, "OBJECT_NAME", input.object_name);
    kv(&mut s, "OBJECT_ID", &input.object_id);
    kv(&mut s, "CENTER_NAME", "EARTH");
    kv(&mut s, "REF_FRAME_A", "RTN");
    kv(&mut s, "REF_FRAME_B", "SC_BODY_1");
    kv(&mut s, "ATTITUDE_DIR", "A2B");
    kv(&mut s, "TIME_SYSTEM", "UTC");
    kv(&mut s, "START_TIME", epoch(&input.times_utc[0]));
    kv(&mut s, "STOP_TIME", epoch(&input.times_utc[n - 1]));
    kv(&mut s, "ATTITUDE_TYPE", "QUATERNION");
    kv(&mut s, "QUATERNION_TYPE", "LAST");
    kv(&mut s, "INTERPOLATION_METHOD", "LINEAR");
    kv(&mut s, "INTERPOLATION_DEGREE", "1");
    s.push_str("META_STOP\n\nDATA_START\n");
    for (t, q) in input.times_utc.iter().zip(input.q_orbital_to_body) {
        let q = rtn_to_body(q);
        let _ = writeln!(
            s,
            "{} {:.12} {:.12} {:.12} {:.12}",
            one_line(epoch(t)),
            q[0],
            q[1],
            q[2],
            q[3]
        );
    }
    s.push_str("DATA_STOP\n");
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// The exported quaternion maps a vector given in RTN to the same body components as the
    /// series' quaternion maps its orbital (T, N, R) components.
    #[test]
    fn rtn_quaternion_maps_rtn_vectors_like_the_orbital_one() {
        let q = Quat::new(0.1, -0.3, 0.2, 0.9).normalize();
        let out = rtn_to_body(&[q.x, q.y, q.z, q.w]);
        let a_rtn = attitude_matrix(&Quat::new(out[0], out[1], out[2], out[3]));
        let a_orb = attitude_matrix(&q);
        let v_rtn = Vector3::new(1.0, 2.0, -0.5); // R, T, N components
        let v_orb = Vector3::new(2.0, -0.5, 1.0); // T, N, R components
        assert!((a_rtn * v_rtn - a_orb * v_orb).norm() < 1e-12);
        assert!(out[3] >= 0.0);
    }

    /// F12 of the security review: a name with line breaks stays on its `OBJECT_NAME` line
    /// (the writer that printed it raw let it forge `OBJECT_ID` and `REF_FRAME_A` lines).
    #[test]
    fn no_value_can_start_a_line_of_its_own() {
        let times = vec!["2019-08-06T10:00:00.000Z".to_string()];
        let q = vec![[0.0, 0.0, 0.0, 1.0]];
        let text = write(&AemInput {
            object_name: "TWIN\nOBJECT_ID = 43595\r\nREF_FRAME_A = EME2000\u{2028}COMMENT",
            object_id: "99999".into(),
            creation_utc: "2024-01-01T00:00:00Z\nX = 1",
            times_utc: &times,
            q_orbital_to_body: &q,
            comments: vec!["run 1\nOBJECT_ID = 1".into()],
        })
        .unwrap();
        let starts = |k: &str| text.lines().filter(|l| l.starts_with(k)).count();
        assert_eq!(starts("OBJECT_ID"), 1, "{text}");
        assert_eq!(starts("REF_FRAME_A"), 1, "{text}");
        assert_eq!(starts("X "), 0, "{text}");
        assert!(
            text.contains(
                "OBJECT_NAME          = TWIN OBJECT_ID = 43595  REF_FRAME_A = EME2000 COMMENT\n"
            ),
            "{text}"
        );
        assert!(text.contains("OBJECT_ID            = 99999\n"), "{text}");
    }

    #[test]
    fn writes_header_meta_and_one_data_line_per_sample() {
        let times = vec![
            "2019-08-06T10:00:00.000Z".to_string(),
            "2019-08-06T10:00:01.000Z".to_string(),
        ];
        let q = vec![[0.0, 0.0, 0.0, 1.0]; 2];
        let text = write(&AemInput {
            object_name: "SiriusSat-1",
            object_id: "43595".into(),
            creation_utc: "2024-01-01T00:00:00Z",
            times_utc: &times,
            q_orbital_to_body: &q,
            comments: vec![],
        })
        .unwrap();
        assert!(text.starts_with("CCSDS_AEM_VERS       = 1.0\n"));
        assert!(text.contains("START_TIME           = 2019-08-06T10:00:00.000\n"));
        assert!(text.contains("QUATERNION_TYPE      = LAST\n"));
        let data: Vec<&str> = text
            .split("DATA_START\n")
            .nth(1)
            .unwrap()
            .lines()
            .take_while(|l| *l != "DATA_STOP")
            .collect();
        assert_eq!(data.len(), 2);
        // Identity orbital → body is the permutation RTN → body, a 120° rotation about
        // (1, 1, 1)/√3: q = (½, ½, ½, ½) up to sign.
        let cells: Vec<f64> = data[0]
            .split(' ')
            .skip(1)
            .map(|x| x.parse().unwrap())
            .collect();
        for c in &cells {
            assert!((c.abs() - 0.5).abs() < 1e-12, "{data:?}");
        }
        assert!(write(&AemInput {
            times_utc: &[],
            q_orbital_to_body: &[],
            ..AemInput {
                object_name: "x",
                object_id: "UNKNOWN".into(),
                creation_utc: "",
                times_utc: &times,
                q_orbital_to_body: &q,
                comments: vec![]
            }
        })
        .is_none());
    }
}
