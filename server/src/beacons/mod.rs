//! SiriusSat-1/2 telemetry uploads: splitting an upload into AX.25 frames and decoding the
//! SPUTNIX beacon (`0x4216`) and extended beacon (`0x4217`) they carry.
//!
//! The byte layout follows `docs/siriussat-beacons.md` ("SiriusSat-1/2 beacon frames: decoder
//! specification", called *the spec* below; section numbers refer to it):
//!
//! * [`crate::radio::containers::split_frames`] cuts an upload into raw frames;
//! * [`decode_frame`] validates one AX.25 frame (spec §1, §2) and decodes the beacon (§3) or
//!   the extended beacon (§4) into a [`Decoded`];
//! * [`encode_extended_beacon`] builds frames for tests and demo data.
//!
//! All multi-byte values are little-endian and unaligned (spec, introduction). Every read goes
//! through a bounds-checked slice access, so no input makes this module panic.

use crate::radio::ax25::Callsign;
use serde_json::{Map, Number, Value};

/// Frame offset of the source address (spec §1; the destination is at 0).
const SOURCE_OFFSET: usize = 7;
/// Frame offset of the AX.25 control byte (spec §1).
const CONTROL_OFFSET: usize = 14;
/// Frame offset of the AX.25 PID byte (spec §1).
const PID_OFFSET: usize = 15;
/// Frame offset of the info-field header (spec §2).
const INFO_OFFSET: usize = 16;
/// Frame offset of the message body: 16 AX.25 bytes + 8 info-header bytes (spec §1, §2).
const BODY_OFFSET: usize = 24;
/// Control byte: I-frame, N(S)=0, N(R)=0, P=0 (spec §1).
const CONTROL_I_FRAME: u8 = 0x00;
/// PID: no layer 3 (spec §1).
const PID_NO_LAYER3: u8 = 0xF0;
/// Message id of the beacon (spec §3).
const MSG_BEACON: u16 = 0x4216;
/// Message id of the extended beacon (spec §4).
const MSG_EXTENDED_BEACON: u16 = 0x4217;
/// Body length of the beacon (spec §3).
const BEACON_BODY_LEN: usize = 66;
/// Body length of the extended beacon (spec §4).
const EXTENDED_BODY_LEN: usize = 81;
/// `sender_addr` of the info header in every known frame (spec §2).
const SENDER_ADDR: u16 = 2;
/// `receiver_addr` of the info header in every known frame (spec §2).
const RECEIVER_ADDR: u16 = 1;

/// What one frame decoded to.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Decoded {
    /// 0x4217 with non-zero sensors: a telemetry sample (spec §4).
    ExtendedBeacon {
        /// Source callsign, `-SSID` appended when non-zero (e.g. `"RS13S-1"`).
        source: String,
        /// Destination callsign (e.g. `"R2ANF"`).
        destination: String,
        /// `mag_x_nT`, `mag_y_nT`, `mag_z_nT` (body frame, nT).
        mag_nt: [f64; 3],
        /// `ang_vel_x_dps`, `ang_vel_y_dps`, `ang_vel_z_dps` (deg/s).
        ang_vel_dps: [f64; 3],
        /// `telemetry_time_s`: onboard clock, Unix seconds (spec §6.7).
        telemetry_time_s: i64,
        /// Every body field of spec §4 by name.
        fields: Map<String, Value>,
    },
    /// 0x4217 whose magnetometer and angular-velocity fields are all zero (sensors not
    /// running, spec §6.10): reported, not a sample.
    AllZeroSensors {
        /// Source callsign, `-SSID` appended when non-zero.
        source: String,
        /// Destination callsign.
        destination: String,
        /// Every body field of spec §4 by name.
        fields: Map<String, Value>,
    },
    /// 0x4216 housekeeping beacon (spec §3).
    Beacon {
        /// Source callsign, `-SSID` appended when non-zero.
        source: String,
        /// Destination callsign.
        destination: String,
        /// Every body field of spec §3 by name, plus the named flag bits of §3.1 as 0/1.
        fields: Map<String, Value>,
    },
}

/// Why a frame failed; `byte` is the offset within the frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error, serde::Serialize)]
#[error("byte {byte}: {reason}")]
pub struct FrameError {
    /// 0-based offset in the frame of the offending byte (or the frame length if it is short).
    pub byte: usize,
    /// What is wrong.
    pub reason: String,
}

impl FrameError {
    fn new(byte: usize, reason: impl Into<String>) -> Self {
        Self {
            byte,
            reason: reason.into(),
        }
    }
}

/// Wire type of a body field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ty {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
}

impl Ty {
    /// Size in bytes.
    const fn size(self) -> usize {
        match self {
            Ty::U8 | Ty::I8 => 1,
            Ty::U16 | Ty::I16 => 2,
            Ty::U32 | Ty::I32 | Ty::F32 => 4,
        }
    }
}

/// One row of a spec field table: name, offset within the body, type.
struct Field {
    name: &'static str,
    offset: usize,
    ty: Ty,
}

/// Shorthand for a [`Field`] table row.
const fn f(name: &'static str, offset: usize, ty: Ty) -> Field {
    Field { name, offset, ty }
}

/// Spec §3: message 0x4216, beacon, 66-byte body. Names and units as in the spec table.
const BEACON_FIELDS: &[Field] = &[
    f("solar_panel1_voltage_mV", 0, Ty::U16),
    f("solar_panel2_voltage_mV", 2, Ty::U16),
    f("solar_panel3_voltage_mV", 4, Ty::U16),
    f("solar_panel1_current_mA", 6, Ty::U16),
    f("solar_panel2_current_mA", 8, Ty::U16),
    f("solar_panel3_current_mA", 10, Ty::U16),
    f("battery_current_mA", 12, Ty::I16),
    f("channel1_current_mA", 14, Ty::U16),
    f("channel2_current_mA", 16, Ty::U16),
    f("channel3_current_mA", 18, Ty::U16),
    f("channel4_current_mA", 20, Ty::U16),
    f("battery_temp1_degC", 22, Ty::I16),
    f("battery_temp2_degC", 24, Ty::I16),
    f("battery_temp3_degC", 26, Ty::I16),
    f("battery_temp4_degC", 28, Ty::I16),
    f("pss_flags1", 30, Ty::U8),
    f("pss_flags2", 31, Ty::U8),
    f("pss_flags3", 32, Ty::U8),
    f("reserved1", 33, Ty::U8),
    f("battery_voltage_mV", 34, Ty::I16),
    f("pss_telemetry_number", 36, Ty::U32),
    f("pss_time_s", 40, Ty::I32),
    f("pss_reset_count", 44, Ty::U8),
    f("pss_status_flags", 45, Ty::U8),
    f("uhf_amp_temp_degC", 46, Ty::I8),
    f("uhf_temp_degC", 47, Ty::I8),
    f("rssi_rx_dBm", 48, Ty::I8),
    f("rssi_idle_dBm", 49, Ty::I8),
    f("forward_power_dBm", 50, Ty::I8),
    f("reflected_power_dBm", 51, Ty::I8),
    f("uhf_reset_count", 52, Ty::U8),
    f("uhf_status_flags", 53, Ty::U8),
    f("uhf_time_s", 54, Ty::I32),
    f("uptime_s", 58, Ty::U32),
    f("uhf_current_mA", 62, Ty::U16),
    f("uhf_voltage_mV", 64, Ty::I16),
];

/// Spec §3.1: named beacon flag bits as (name, body offset, mask), read **MSB-first** (the
/// first flag of a byte is its most significant bit), as the SatNOGS project's own decoder
/// reads them (Kaitai struct `siriussat` of `satnogs-decoders`, `b1` fields in Kaitai's default
/// big-endian bit order; checked on every real frame by `val_beacons_agree_with_satnogs_decoders`).
/// The raw bytes `pss_flags1..3` are kept beside the flags.
const BEACON_FLAGS: &[(&str, usize, u8)] = &[
    ("uab_crit", 30, 0x80),
    ("uab_min", 30, 0x40),
    ("heater2_manual", 30, 0x20),
    ("heater1_manual", 30, 0x10),
    ("heater2_on", 30, 0x08),
    ("heater1_on", 30, 0x04),
    ("tab_max", 30, 0x02),
    ("tab_min", 30, 0x01),
    ("channel4_on", 31, 0x80),
    ("channel3_on", 31, 0x40),
    ("channel2_on", 31, 0x20),
    ("channel1_on", 31, 0x10),
    ("channel4_current_limit", 31, 0x08),
    ("channel3_current_limit", 31, 0x04),
    ("channel2_current_limit", 31, 0x02),
    ("channel1_current_limit", 31, 0x01),
    ("charger", 32, 0x01),
];

/// Spec §3.1: the 7 reserved bits of body byte 32 (`reserved0`), its upper seven (MSB-first:
/// `reserved0` comes first, `charger` is the last bit): (offset, shift).
const BEACON_RESERVED0: (usize, u32) = (32, 1);

/// Spec §4: message 0x4217, extended beacon, 81-byte body. Names and units as in the spec.
const EXTENDED_FIELDS: &[Field] = &[
    f("board_temp_degC", 0, Ty::I16),
    f("mag_x_nT", 2, Ty::F32),
    f("mag_y_nT", 6, Ty::F32),
    f("mag_z_nT", 10, Ty::F32),
    f("ang_vel_x_dps", 14, Ty::F32),
    f("ang_vel_y_dps", 18, Ty::F32),
    f("ang_vel_z_dps", 22, Ty::F32),
    f("reset_count", 26, Ty::U8),
    f("last_reset_reason", 27, Ty::U8),
    f("status_flags", 28, Ty::U8),
    f("telemetry_time_s", 29, Ty::I32),
    f("payload_flags", 33, Ty::U8),
    f("payload_telemetry_time_s", 34, Ty::I32),
    f("payload_board_temp_raw", 38, Ty::I16),
    f("payload_cpu_temp_raw", 40, Ty::I16),
    f("payload_current1_raw", 42, Ty::U16),
    f("payload_current2_raw", 44, Ty::U16),
    f("payload_reset_count", 46, Ty::U8),
    f("payload_reset_time_s", 47, Ty::I32),
    f("ch1_count_rate", 51, Ty::U16),
    f("ch2_count_rate", 53, Ty::U16),
    f("ch3_count_rate", 55, Ty::U16),
    f("ch4_count_rate", 57, Ty::U16),
    f("ch5_count_rate", 59, Ty::U16),
    f("ch6_count_rate", 61, Ty::U16),
    f("seg1_ptr_end", 63, Ty::U16),
    f("seg1_ptr_write", 65, Ty::U16),
    f("seg2_ptr_end", 67, Ty::U16),
    f("seg2_ptr_write", 69, Ty::U16),
    f("seg3_ptr_end", 71, Ty::U16),
    f("seg3_ptr_write", 73, Ty::U16),
    f("last_event_ch1_1", 75, Ty::U8),
    f("last_event_ch1_2", 76, Ty::U8),
    f("last_event_ch1_3", 77, Ty::U8),
    f("last_event_ch2_1", 78, Ty::U8),
    f("last_event_ch2_2", 79, Ty::U8),
    f("last_event_ch2_3", 80, Ty::U8),
];

/// Extended-beacon magnetometer field names (spec §4).
const MAG_FIELDS: [&str; 3] = ["mag_x_nT", "mag_y_nT", "mag_z_nT"];
/// Extended-beacon angular-velocity field names (spec §4).
const ANG_VEL_FIELDS: [&str; 3] = ["ang_vel_x_dps", "ang_vel_y_dps", "ang_vel_z_dps"];

/// `N` bytes at `offset`, if the slice holds them.
fn take<const N: usize>(bytes: &[u8], offset: usize) -> Option<[u8; N]> {
    bytes.get(offset..offset.checked_add(N)?)?.try_into().ok()
}

/// Little-endian u16 at frame offset `offset`.
fn frame_u16(frame: &[u8], offset: usize) -> Result<u16, FrameError> {
    take::<2>(frame, offset)
        .map(u16::from_le_bytes)
        .ok_or_else(|| FrameError::new(frame.len(), "frame ends inside the info header"))
}

/// Decodes one body field (spec §3, §4) to a JSON value; floats must be finite.
fn read_field(body: &[u8], field: &Field) -> Result<Value, FrameError> {
    let at = BODY_OFFSET + field.offset;
    let short = || FrameError::new(at, format!("frame ends inside field {}", field.name));
    let raw = field
        .offset
        .checked_add(field.ty.size())
        .and_then(|end| body.get(field.offset..end))
        .ok_or_else(short)?;
    let value = match field.ty {
        Ty::U8 => take::<1>(raw, 0).map(|b| Value::from(u8::from_le_bytes(b))),
        Ty::I8 => take::<1>(raw, 0).map(|b| Value::from(i8::from_le_bytes(b))),
        Ty::U16 => take::<2>(raw, 0).map(|b| Value::from(u16::from_le_bytes(b))),
        Ty::I16 => take::<2>(raw, 0).map(|b| Value::from(i16::from_le_bytes(b))),
        Ty::U32 => take::<4>(raw, 0).map(|b| Value::from(u32::from_le_bytes(b))),
        Ty::I32 => take::<4>(raw, 0).map(|b| Value::from(i32::from_le_bytes(b))),
        Ty::F32 => {
            let x = take::<4>(raw, 0)
                .map(f32::from_le_bytes)
                .ok_or_else(short)?;
            if x.is_nan() {
                return Err(FrameError::new(at, format!("{} is NaN", field.name)));
            }
            if x.is_infinite() {
                return Err(FrameError::new(at, format!("{} is infinite", field.name)));
            }
            Number::from_f64(f64::from(x)).map(Value::Number)
        }
    };
    value.ok_or_else(short)
}

/// Decodes every field of a spec table into a map.
fn read_fields(body: &[u8], table: &[Field]) -> Result<Map<String, Value>, FrameError> {
    let mut fields = Map::new();
    for field in table {
        fields.insert(field.name.to_string(), read_field(body, field)?);
    }
    Ok(fields)
}

/// A decoded numeric field as f64 (the field is always present after [`read_fields`]).
fn field_f64(fields: &Map<String, Value>, name: &str) -> Result<f64, FrameError> {
    fields
        .get(name)
        .and_then(Value::as_f64)
        .ok_or_else(|| FrameError::new(BODY_OFFSET, format!("field {name} missing")))
}

/// The info header after the AX.25 header (spec §2): the message id with its field table, the
/// sender and receiver addresses, and the body length, which must be the message's.
fn info_header(frame: &[u8]) -> Result<(u16, &'static [Field], usize), FrameError> {
    let msg_id = frame_u16(frame, INFO_OFFSET)?;
    let (expected_body, table) = match msg_id {
        MSG_BEACON => (BEACON_BODY_LEN, BEACON_FIELDS),
        MSG_EXTENDED_BEACON => (EXTENDED_BODY_LEN, EXTENDED_FIELDS),
        other => {
            return Err(FrameError::new(
                INFO_OFFSET,
                format!("unknown message id 0x{other:04x}"),
            ))
        }
    };
    let sender = frame_u16(frame, INFO_OFFSET + 2)?;
    if sender != SENDER_ADDR {
        return Err(FrameError::new(
            INFO_OFFSET + 2,
            format!("sender_addr {sender}, expected {SENDER_ADDR}"),
        ));
    }
    let receiver = frame_u16(frame, INFO_OFFSET + 4)?;
    if receiver != RECEIVER_ADDR {
        return Err(FrameError::new(
            INFO_OFFSET + 4,
            format!("receiver_addr {receiver}, expected {RECEIVER_ADDR}"),
        ));
    }
    let body_len = usize::from(frame_u16(frame, INFO_OFFSET + 6)?);
    if body_len != expected_body {
        return Err(FrameError::new(
            INFO_OFFSET + 6,
            format!("body length {body_len}, message 0x{msg_id:04x} has {expected_body}"),
        ));
    }
    Ok((msg_id, table, body_len))
}

/// §3.1 flag bits as 0/1 integers (MSB-first, as SatNOGS) and `reserved0`.
pub fn decode_frame(frame: &[u8]) -> Result<Decoded, FrameError> {
    if frame.len() < BODY_OFFSET {
        return Err(FrameError::new(
            frame.len(),
            format!(
                "frame is {} bytes; the AX.25 and info headers need {BODY_OFFSET}",
                frame.len()
            ),
        ));
    }
    let address = |start, last| {
        Callsign::decode(frame, start, last)
            .map(|c| c.to_string())
            .map_err(|(byte, reason)| FrameError::new(byte, reason))
    };
    let destination = address(0, false)?;
    let source = address(SOURCE_OFFSET, true)?;
    match frame.get(CONTROL_OFFSET) {
        Some(&CONTROL_I_FRAME) => {}
        other => {
            return Err(FrameError::new(
                CONTROL_OFFSET,
                format!("control byte {other:02x?}, expected 0x00"),
            ))
        }
    }
    match frame.get(PID_OFFSET) {
        Some(&PID_NO_LAYER3) => {}
        other => {
            return Err(FrameError::new(
                PID_OFFSET,
                format!("PID {other:02x?}, expected 0xf0"),
            ))
        }
    }
    let (msg_id, table, body_len) = info_header(frame)?;
    let total = BODY_OFFSET + body_len;
    if frame.len() < total {
        return Err(FrameError::new(
            frame.len(),
            format!(
                "frame truncated: {} bytes, message 0x{msg_id:04x} needs {total}",
                frame.len()
            ),
        ));
    }
    if frame.len() > total {
        return Err(FrameError::new(
            total,
            format!("{} unexpected bytes after the body", frame.len() - total),
        ));
    }
    let body = frame
        .get(BODY_OFFSET..total)
        .ok_or_else(|| FrameError::new(frame.len(), "frame truncated"))?;
    let mut fields = read_fields(body, table)?;

    if msg_id == MSG_BEACON {
        for &(name, offset, mask) in BEACON_FLAGS {
            let bit = body.get(offset).map_or(0, |b| u8::from(b & mask != 0));
            fields.insert(name.to_string(), Value::from(bit));
        }
        let (offset, shift) = BEACON_RESERVED0;
        let reserved0 = body.get(offset).map_or(0, |b| b >> shift);
        fields.insert("reserved0".to_string(), Value::from(reserved0));
        return Ok(Decoded::Beacon {
            source,
            destination,
            fields,
        });
    }

    let mut mag_nt = [0.0; 3];
    for (slot, name) in mag_nt.iter_mut().zip(MAG_FIELDS) {
        *slot = field_f64(&fields, name)?;
    }
    let mut ang_vel_dps = [0.0; 3];
    for (slot, name) in ang_vel_dps.iter_mut().zip(ANG_VEL_FIELDS) {
        *slot = field_f64(&fields, name)?;
    }
    if mag_nt.iter().chain(&ang_vel_dps).all(|&x| x == 0.0) {
        return Ok(Decoded::AllZeroSensors {
            source,
            destination,
            fields,
        });
    }
    let telemetry_time_s = fields
        .get("telemetry_time_s")
        .and_then(Value::as_i64)
        .ok_or_else(|| FrameError::new(BODY_OFFSET + 29, "field telemetry_time_s missing"))?;
    Ok(Decoded::ExtendedBeacon {
        source,
        destination,
        mag_nt,
        ang_vel_dps,
        telemetry_time_s,
        fields,
    })
}
// ---------------------------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------------------------

/// Builds an extended-beacon frame (spec §1, §2, §4; the inverse of [`decode_frame`] for
/// `0x4217`), used by tests and by the demo data: destination and source addresses (callsigns
/// with optional SSIDs like `"RS13S-1"`, `"R2ANF"`; see the address rules below), control
/// `0x00`, PID `0xF0`, info header `17 42 02 00 01 00 51 00`, and an 81-byte body with
/// `mag_x/y/z_nT`, `ang_vel_x/y/z_dps` and `telemetry_time_s` set, every other field zero.
///
/// Callsigns are uppercased, stripped to letters and digits and cut to 6 characters; an SSID
/// outside 0–15 encodes as 0. The result is always 105 bytes.
pub fn encode_extended_beacon(
    source: &str,
    destination: &str,
    mag_nt: [f32; 3],
    ang_vel_dps: [f32; 3],
    telemetry_time_s: i32,
) -> Vec<u8> {
    let mut out = Vec::with_capacity(BODY_OFFSET + EXTENDED_BODY_LEN);
    // Best effort (see `Callsign::lenient`): test and demo frames never fail to build.
    out.extend_from_slice(&Callsign::lenient(destination).encode(false));
    out.extend_from_slice(&Callsign::lenient(source).encode(true));
    out.push(CONTROL_I_FRAME);
    out.push(PID_NO_LAYER3);
    for word in [
        MSG_EXTENDED_BEACON,
        SENDER_ADDR,
        RECEIVER_ADDR,
        EXTENDED_BODY_LEN as u16,
    ] {
        out.extend_from_slice(&word.to_le_bytes());
    }
    let mut body = [0u8; EXTENDED_BODY_LEN];
    let mut put = |offset: usize, bytes: [u8; 4]| {
        if let Some(slot) = body.get_mut(offset..offset + 4) {
            slot.copy_from_slice(&bytes);
        }
    };
    // Offsets from the spec §4 table.
    let [mag_x, mag_y, mag_z] = mag_nt;
    let [ang_x, ang_y, ang_z] = ang_vel_dps;
    put(2, mag_x.to_le_bytes());
    put(6, mag_y.to_le_bytes());
    put(10, mag_z.to_le_bytes());
    put(14, ang_x.to_le_bytes());
    put(18, ang_y.to_le_bytes());
    put(22, ang_z.to_le_bytes());
    put(29, telemetry_time_s.to_le_bytes());
    out.extend_from_slice(&body);
    out
}

/// Every field name the decoder gives (spec §3, §3.1 flags, §4): what a housekeeping limit
/// may name.
pub fn field_names() -> impl Iterator<Item = &'static str> {
    BEACON_FIELDS
        .iter()
        .map(|f| f.name)
        .chain(BEACON_FLAGS.iter().map(|(name, _, _)| *name))
        .chain(EXTENDED_FIELDS.iter().map(|f| f.name))
}

/// Builds a housekeeping beacon frame (spec §1, §2, §3; the inverse of [`decode_frame`] for
/// `0x4216`), for tests and the demo data: the named body fields of spec §3 set to `values`
/// (rounded and clamped to their wire type), the named flags of §3.1 set when non-zero, every
/// other byte zero. Unknown names are ignored. The result is always 90 bytes.
pub fn encode_beacon(source: &str, destination: &str, values: &[(&str, f64)]) -> Vec<u8> {
    let mut out = Vec::with_capacity(BODY_OFFSET + BEACON_BODY_LEN);
    out.extend_from_slice(&Callsign::lenient(destination).encode(false));
    out.extend_from_slice(&Callsign::lenient(source).encode(true));
    out.push(CONTROL_I_FRAME);
    out.push(PID_NO_LAYER3);
    for word in [
        MSG_BEACON,
        SENDER_ADDR,
        RECEIVER_ADDR,
        BEACON_BODY_LEN as u16,
    ] {
        out.extend_from_slice(&word.to_le_bytes());
    }
    let mut body = [0u8; BEACON_BODY_LEN];
    for &(name, value) in values {
        if let Some(f) = BEACON_FIELDS.iter().find(|f| f.name == name) {
            let v = value.round();
            let bytes: Vec<u8> = match f.ty {
                Ty::U8 => vec![v.clamp(0.0, 255.0) as u8],
                Ty::I8 => (v.clamp(-128.0, 127.0) as i8).to_le_bytes().to_vec(),
                Ty::U16 => (v.clamp(0.0, 65535.0) as u16).to_le_bytes().to_vec(),
                Ty::I16 => (v.clamp(-32768.0, 32767.0) as i16).to_le_bytes().to_vec(),
                Ty::U32 => (v.clamp(0.0, u32::MAX as f64) as u32)
                    .to_le_bytes()
                    .to_vec(),
                Ty::I32 => (v.clamp(i32::MIN as f64, i32::MAX as f64) as i32)
                    .to_le_bytes()
                    .to_vec(),
                Ty::F32 => (value as f32).to_le_bytes().to_vec(),
            };
            if let Some(slot) = body.get_mut(f.offset..f.offset + bytes.len()) {
                slot.copy_from_slice(&bytes);
            }
        } else if let Some((_, offset, mask)) = BEACON_FLAGS.iter().find(|(n, _, _)| *n == name) {
            if value != 0.0 {
                body[*offset] |= mask;
            }
        }
    }
    out.extend_from_slice(&body);
    out
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_containers;
