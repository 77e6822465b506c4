//! The uplink package (format version 1, `docs/uplink.md`): the control gains and the sensor-bias
//! corrections for the UHF link and its CRC-32; and the decoder that says what is wrong with a
//! bad package, AX.25 frame or KISS frame (framing from [`super::ax25`] and [`super::kiss`]).
use super::ax25::{Callsign, CONTROL_UI, FCS, PID_NO_LAYER3};
use super::kiss::{self, FEND};
use crc::{Crc, CRC_32_ISO_HDLC};
use serde::Serialize;

/// `MGUP`: MagOps uplink package.
pub const MAGIC: [u8; 4] = *b"MGUP";
pub const VERSION: u8 = 1;
/// Package length [bytes].
pub const LEN: usize = 50;
const CRC32: Crc<u32> = Crc::<u32>::new(&CRC_32_ISO_HDLC);

/// What a package carries, in physical units.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Fields {
    pub version: u8,
    pub norad_id: u32,
    /// Per-satellite sequence number.
    pub sequence: u32,
    /// Unix seconds.
    pub created_unix_s: u32,
    pub valid_from_unix_s: u32,
    pub valid_until_unix_s: u32,
    /// `k_ω` [A·m²·s/T] (float32).
    pub k_omega: f32,
    /// `k_a` [A·m²/T] (float32).
    pub k_a: f32,
    /// Magnetometer bias to subtract [nT], 1 nT steps.
    #[serde(rename = "mag_bias_nT")]
    pub mag_bias_nt: [i16; 3],
    /// Gyro bias to subtract [deg/s], stored in 0.001 deg/s steps.
    pub gyro_bias_mdps: [i16; 3],
}

/// Why bytes are not a valid package, frame or KISS frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize)]
pub enum DecodeError {
    #[error("truncated: {what} needs {needed} bytes, got {got}")]
    Truncated {
        what: &'static str,
        needed: usize,
        got: usize,
    },
    #[error("not a MagOps package: bytes 0–3 are {found}, expected 4D475550 (\"MGUP\")")]
    BadMagic { found: String },
    #[error("wrong version: byte 4 is {found}, this decoder reads version {VERSION}")]
    WrongVersion { found: u8 },
    #[error("bad CRC: bytes 46–49 hold {found:08X}, the package sums to {computed:08X}")]
    BadCrc { found: u32, computed: u32 },
    #[error("bad FCS: the last two bytes hold {found:04X}, the frame sums to {computed:04X}")]
    BadFcs { found: u16, computed: u16 },
    #[error("not an AX.25 UI frame: {reason}")]
    BadFrame { reason: String },
    #[error("bad KISS framing at byte {byte}: {reason}")]
    BadKiss { byte: usize, reason: String },
    #[error("{extra} bytes after the package")]
    TrailingBytes { extra: usize },
}

/// A value that does not fit its field's encoding.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{field}` = {value} does not fit the package ({range})")]
pub struct RangeError {
    pub field: &'static str,
    pub value: f64,
    pub range: &'static str,
}

fn to_i16(
    field: &'static str,
    value: f64,
    scale: f64,
    range: &'static str,
) -> Result<i16, RangeError> {
    let v = (value * scale).round();
    if !(v.is_finite() && (-32767.0..=32767.0).contains(&v)) {
        return Err(RangeError {
            field,
            value,
            range,
        });
    }
    Ok(v as i16)
}

/// A package's physical values, before encoding: [`Fields::new`] checks that each fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physical {
    pub norad_id: u32,
    pub sequence: u32,
    pub created_unix_s: u32,
    pub valid_from_unix_s: u32,
    pub valid_until_unix_s: u32,
    /// Rate-damping gain k_ω of m = −k_ω B×Ω − k_a B×S.
    pub k_omega: f64,
    /// Alignment gain k_a.
    pub k_a: f64,
    /// Magnetometer bias to subtract on board, body frame, nT.
    pub mag_bias_nt: [f64; 3],
    /// Angular-velocity-sensor bias to subtract on board, body frame, deg/s.
    pub gyro_bias_dps: [f64; 3],
}

impl Fields {
    /// Encodes physical values, refusing any that do not fit their field.
    pub fn new(p: &Physical) -> Result<Self, RangeError> {
        let Physical {
            norad_id,
            sequence,
            created_unix_s: created,
            valid_from_unix_s: valid_from,
            valid_until_unix_s: valid_until,
            k_omega,
            k_a,
            mag_bias_nt,
            gyro_bias_dps,
        } = *p;
        for (field, v) in [("k_omega", k_omega), ("k_a", k_a)] {
            if !(v.is_finite() && v >= 0.0 && v <= f32::MAX as f64) {
                return Err(RangeError {
                    field,
                    value: v,
                    range: "a finite float32 ≥ 0",
                });
            }
        }
        let mut b = [0i16; 3];
        let mut w = [0i16; 3];
        for i in 0..3 {
            b[i] = to_i16(
                ["mag_bias_x_nT", "mag_bias_y_nT", "mag_bias_z_nT"][i],
                mag_bias_nt[i],
                1.0,
                "±32767 nT",
            )?;
            w[i] = to_i16(
                ["gyro_bias_x_dps", "gyro_bias_y_dps", "gyro_bias_z_dps"][i],
                gyro_bias_dps[i],
                1000.0,
                "±32.767 deg/s",
            )?;
        }
        Ok(Self {
            version: VERSION,
            norad_id,
            sequence,
            created_unix_s: created,
            valid_from_unix_s: valid_from,
            valid_until_unix_s: valid_until,
            k_omega: k_omega as f32,
            k_a: k_a as f32,
            mag_bias_nt: b,
            gyro_bias_mdps: w,
        })
    }

    /// The 50 bytes of the package (little-endian, CRC-32/ISO-HDLC over bytes 0–45 last).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(LEN);
        out.extend_from_slice(&MAGIC);
        out.push(self.version);
        out.push(0); // reserved
        for v in [
            self.norad_id,
            self.sequence,
            self.created_unix_s,
            self.valid_from_unix_s,
            self.valid_until_unix_s,
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.k_omega.to_le_bytes());
        out.extend_from_slice(&self.k_a.to_le_bytes());
        for v in self.mag_bias_nt.iter().chain(&self.gyro_bias_mdps) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        let crc = CRC32.checksum(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Decodes a package (exactly 50 bytes).
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() < 5 {
            return Err(DecodeError::Truncated {
                what: "the package header",
                needed: 5,
                got: bytes.len(),
            });
        }
        if bytes[..4] != MAGIC {
            return Err(DecodeError::BadMagic {
                found: hex::encode_upper(&bytes[..4]),
            });
        }
        if bytes[4] != VERSION {
            return Err(DecodeError::WrongVersion { found: bytes[4] });
        }
        if bytes.len() < LEN {
            return Err(DecodeError::Truncated {
                what: "a version 1 package",
                needed: LEN,
                got: bytes.len(),
            });
        }
        if bytes.len() > LEN {
            return Err(DecodeError::TrailingBytes {
                extra: bytes.len() - LEN,
            });
        }
        let found = u32::from_le_bytes([bytes[46], bytes[47], bytes[48], bytes[49]]);
        let computed = CRC32.checksum(&bytes[..46]);
        if found != computed {
            return Err(DecodeError::BadCrc { found, computed });
        }
        let u32_at =
            |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        let f32_at =
            |i: usize| f32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
        let i16_at = |i: usize| i16::from_le_bytes([bytes[i], bytes[i + 1]]);
        Ok(Self {
            version: bytes[4],
            norad_id: u32_at(6),
            sequence: u32_at(10),
            created_unix_s: u32_at(14),
            valid_from_unix_s: u32_at(18),
            valid_until_unix_s: u32_at(22),
            k_omega: f32_at(26),
            k_a: f32_at(30),
            mag_bias_nt: [i16_at(34), i16_at(36), i16_at(38)],
            gyro_bias_mdps: [i16_at(40), i16_at(42), i16_at(44)],
        })
    }
}

/// The wrapping a package came in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Layer {
    Package,
    Ax25,
    Kiss,
}

/// A package unwrapped from its wrapping, and which wrapping it was.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Unwrapped {
    /// `package`, `ax25` (with FCS) or `kiss`.
    pub layer: Layer,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub destination: Option<String>,
    pub fields: Fields,
}

fn parse_frame(frame: &[u8]) -> Result<(String, String, &[u8]), DecodeError> {
    if frame.len() < 16 {
        return Err(DecodeError::Truncated {
            what: "the AX.25 header",
            needed: 16,
            got: frame.len(),
        });
    }
    if frame[6] & 1 != 0 || frame[13] & 1 != 1 {
        return Err(DecodeError::BadFrame {
            reason: "expected exactly two addresses (no digipeaters)".into(),
        });
    }
    if frame[14] != CONTROL_UI {
        return Err(DecodeError::BadFrame {
            reason: format!("control byte {:#04x}, a UI frame has 0x03", frame[14]),
        });
    }
    if frame[15] != PID_NO_LAYER3 {
        return Err(DecodeError::BadFrame {
            reason: format!("PID {:#04x}, expected 0xF0", frame[15]),
        });
    }
    let address = |start, last| {
        Callsign::decode(frame, start, last)
            .map(|c| c.to_string())
            .map_err(|(_, reason)| DecodeError::BadFrame { reason })
    };
    Ok((address(7, true)?, address(0, false)?, &frame[16..]))
}

/// Decodes a package, its AX.25 frame (with FCS) or its KISS frame (without FCS), by what the
/// bytes start with: FEND for KISS, `MGUP` for a bare package, else an AX.25 frame.
pub fn decode_any(bytes: &[u8]) -> Result<Unwrapped, DecodeError> {
    if bytes.first() == Some(&FEND) {
        let frame = kiss::unwrap_one(bytes)
            .map_err(|(byte, reason)| DecodeError::BadKiss { byte, reason })?;
        let (source, destination, info) = parse_frame(&frame)?;
        return Ok(Unwrapped {
            layer: Layer::Kiss,
            source: Some(source),
            destination: Some(destination),
            fields: Fields::decode(info)?,
        });
    }
    if bytes.starts_with(&MAGIC) || bytes.len() < 18 {
        return Ok(Unwrapped {
            layer: Layer::Package,
            source: None,
            destination: None,
            fields: Fields::decode(bytes)?,
        });
    }
    let (body, fcs) = bytes.split_at(bytes.len() - 2);
    let found = u16::from_le_bytes([fcs[0], fcs[1]]);
    let computed = FCS.checksum(body);
    if found != computed {
        return Err(DecodeError::BadFcs { found, computed });
    }
    let (source, destination, info) = parse_frame(body)?;
    Ok(Unwrapped {
        layer: Layer::Ax25,
        source: Some(source),
        destination: Some(destination),
        fields: Fields::decode(info)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::radio::ax25::with_fcs;
    use crate::radio::kiss::wrap as kiss;
    use proptest::prelude::*;

    fn ax25_frame(destination: &str, source: &str, package: &[u8]) -> Vec<u8> {
        crate::radio::ax25::ui_frame(
            &Callsign::parse(destination).unwrap(),
            &Callsign::parse(source).unwrap(),
            package,
        )
    }

    fn unkiss(bytes: &[u8]) -> Result<Vec<u8>, (usize, String)> {
        kiss::unwrap_one(bytes)
    }

    fn sample() -> Fields {
        Fields::new(&Physical {
            norad_id: 43595,
            sequence: 7,
            created_unix_s: 1_700_000_000,
            valid_from_unix_s: 1_700_000_000,
            valid_until_unix_s: 1_700_086_400,
            k_omega: 2.0e4,
            k_a: 10.0,
            mag_bias_nt: [4980.0, -560.0, -4710.0],
            gyro_bias_dps: [5.94, 1.72, 1.28],
        })
        .unwrap()
    }

    #[test]
    fn val_crc_check_values() {
        // The published check values of both CRCs over "123456789" (Williams; reveng catalogue).
        assert_eq!(CRC32.checksum(b"123456789"), 0xCBF4_3926);
        assert_eq!(FCS.checksum(b"123456789"), 0x906E);
    }

    #[test]
    fn every_kind_of_damage_is_named() {
        let p = sample().encode();
        assert_eq!(p.len(), LEN);
        let mut bad = p.clone();
        bad[30] ^= 1;
        assert!(matches!(
            Fields::decode(&bad),
            Err(DecodeError::BadCrc { .. })
        ));
        let mut v2 = p.clone();
        v2[4] = 2;
        assert_eq!(
            Fields::decode(&v2),
            Err(DecodeError::WrongVersion { found: 2 })
        );
        assert!(matches!(
            Fields::decode(&p[..20]),
            Err(DecodeError::Truncated {
                needed: 50,
                got: 20,
                ..
            })
        ));
        assert!(matches!(
            Fields::decode(b"XXXX\x01"),
            Err(DecodeError::BadMagic { .. })
        ));
        let frame = with_fcs(&ax25_frame("RS13S", "R2ANF", &p));
        let mut badfcs = frame.clone();
        let n = badfcs.len();
        badfcs[n - 1] ^= 0xFF;
        assert!(matches!(
            decode_any(&badfcs),
            Err(DecodeError::BadFcs { .. })
        ));
        let d = decode_any(&frame).unwrap();
        assert_eq!(
            (d.layer, d.source.as_deref(), d.destination.as_deref()),
            (Layer::Ax25, Some("R2ANF"), Some("RS13S"))
        );
        let mut k = kiss(&ax25_frame("RS13S", "R2ANF", &p));
        assert_eq!(decode_any(&k).unwrap().fields, sample());
        k.pop();
        assert!(matches!(decode_any(&k), Err(DecodeError::BadKiss { .. })));
        assert!(Fields::new(&Physical {
            norad_id: 1,
            sequence: 1,
            created_unix_s: 0,
            valid_from_unix_s: 0,
            valid_until_unix_s: 0,
            k_omega: 1.0,
            k_a: 1.0,
            mag_bias_nt: [40_000.0, 0.0, 0.0],
            gyro_bias_dps: [0.0; 3]
        })
        .is_err());
        assert!(Fields::new(&Physical {
            norad_id: 1,
            sequence: 1,
            created_unix_s: 0,
            valid_from_unix_s: 0,
            valid_until_unix_s: 0,
            k_omega: -1.0,
            k_a: 1.0,
            mag_bias_nt: [0.0; 3],
            gyro_bias_dps: [0.0; 3]
        })
        .is_err());
    }

    proptest! {
        #[test]
        fn encode_decode_round_trip(norad in 0u32..=339_999, seq: u32, t: u32, kw in 0.0f64..1e7, ka in 0.0f64..1e5,
                                    b in prop::array::uniform3(-32767.0f64..32767.0), w in prop::array::uniform3(-32.7f64..32.7)) {
            let f = Fields::new(&Physical { norad_id: norad, sequence: seq, created_unix_s: t, valid_from_unix_s: t, valid_until_unix_s: t.saturating_add(86_400), k_omega: kw, k_a: ka, mag_bias_nt: b, gyro_bias_dps: w }).unwrap();
            let p = f.encode();
            prop_assert_eq!(&Fields::decode(&p).unwrap(), &f);
            let frame = ax25_frame("RS13S", "R2ANF-1", &p);
            prop_assert_eq!(&decode_any(&with_fcs(&frame)).unwrap().fields, &f);
            prop_assert_eq!(&decode_any(&kiss(&frame)).unwrap().fields, &f);
            for i in 0..3 {
                prop_assert!((f.mag_bias_nt[i] as f64 - b[i]).abs() <= 0.5);
                prop_assert!((f.gyro_bias_mdps[i] as f64 / 1000.0 - w[i]).abs() <= 0.0005);
            }
        }

        #[test]
        fn kiss_escapes_fend_and_fesc_anywhere(frame in prop::collection::vec(prop::sample::select(vec![0xC0u8, 0xDB, 0xDC, 0xDD, 0x00, 0x41]), 0..64)) {
            let k = kiss(&frame);
            prop_assert_eq!(k[0], FEND);
            prop_assert_eq!(*k.last().unwrap(), FEND);
            prop_assert!(!k[1..k.len() - 1].contains(&FEND));
            prop_assert_eq!(unkiss(&k).unwrap(), frame);
        }
    }
}
