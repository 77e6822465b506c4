//! The decoder against real frames, the SatNOGS project's own decoder and its own encoder.
use super::*;
use crate::radio::containers::{parse_hex, split_frames, FrameFormat};

/// The six frames of SatNOGS observation 219992 (spec §5), in file order:
/// `data_219992_2018-08-22T13-46-52` … `T13-50-22`, hex from `xxd -p`.
pub(super) const FRAME_13_46_52: &str =
    "a464829c8c4060a4a66266a6406300f0174202000100510000000000000000000000000000000000\
    00000000000000000000000000000000000000000000000000000000000000000000000000000000\
    00000000000000000000000000000000000000000000000000";
const FRAME_13_47_22: &str =
    "a464829c8c4060a4a66266a6406300f0174202000100510000000000000000000000000000000000\
    00000000000000000000000000000000000000000000000000000000000000000000000000000000\
    00000000000000000000000000000000000000000000000000";
pub(super) const FRAME_13_48_22: &str =
    "a464829c8c4060a4a66266a6406300f01642020001004200d914db14ea0c25000200950023000000\
    0400000000000400040004000400002000001b1f7b2600003b0a195be80405058e811f0e680e3c0a\
    195b702600001c00431f";
pub(super) const FRAME_13_48_52: &str =
    "a464829c8c4060a4a66266a6406300f016420200010042002615491252093c0002008e001b000100\
    000002000000040004000400040000200000141f99260000590a195be804050586821f0e680e5a0a\
    195b8e2600001c00431f";
pub(super) const FRAME_13_49_22: &str =
    "a464829c8c4060a4a66266a6406300f0174202000100510000000000000000000000000000000000\
    00000000000000000000000000000000000000000000000000000000000000000000000000000000\
    00000000000000000000000000000000000000000000000000";
pub(super) const FRAME_13_50_22: &str =
    "a464829c8c4060a4a66266a6406300f01642020001004200c9143814d10489000000880424000000\
    000002000100050005000500050000200000141ff3260000b30a195be804060685821f0f680eb40a\
    195be82600001d00481f";

const REAL_FRAMES: [&str; 6] = [
    FRAME_13_46_52,
    FRAME_13_47_22,
    FRAME_13_48_22,
    FRAME_13_48_52,
    FRAME_13_49_22,
    FRAME_13_50_22,
];

pub(super) fn hex(s: &str) -> Vec<u8> {
    let clean: String = s.split_whitespace().collect();
    match parse_hex(clean.as_bytes()) {
        Ok(bytes) => bytes,
        Err(e) => panic!("test hex: {} at {}", e.reason, e.at),
    }
}

pub(super) fn real_frames() -> Vec<Vec<u8>> {
    REAL_FRAMES.iter().map(|s| hex(s)).collect()
}

pub(super) fn fields_of(decoded: &Decoded) -> &Map<String, Value> {
    match decoded {
        Decoded::ExtendedBeacon { fields, .. }
        | Decoded::AllZeroSensors { fields, .. }
        | Decoded::Beacon { fields, .. } => fields,
    }
}

pub(super) fn int(fields: &Map<String, Value>, name: &str) -> i64 {
    fields
        .get(name)
        .and_then(Value::as_i64)
        .unwrap_or_else(|| panic!("no integer field {name}"))
}

/// SatNOGS's names (satnogs-decoders, Kaitai struct `siriussat`) of the beacon's flag bits
/// and `reserved0`, in their order in the struct, with ours.
const SATNOGS_FLAG_NAMES: [(&str, &str); 18] = [
    ("uab_crit", "uab_crit"),
    ("uab_min", "uab_min"),
    ("heater2_manual", "heater2_manual"),
    ("heater1_manual", "heater1_manual"),
    ("heater2_on", "heater2_on"),
    ("heater1_on", "heater1_on"),
    ("tab_max", "tab_max"),
    ("tab_min", "tab_min"),
    ("channelon4", "channel4_on"),
    ("channelon3", "channel3_on"),
    ("channelon2", "channel2_on"),
    ("channelon1", "channel1_on"),
    ("ich_limit4", "channel4_current_limit"),
    ("ich_limit3", "channel3_current_limit"),
    ("ich_limit2", "channel2_current_limit"),
    ("ich_limit1", "channel1_current_limit"),
    ("reserved0", "reserved0"),
    ("charger", "charger"),
];

/// Every decoded field of every real frame (`tests/data/satnogs-219992`) against what the
/// SatNOGS project's own decoder makes of the same files:
/// `tests/data/satnogs-decoders-219992.json` is the output of
/// `tests/tools/satnogs_siriussat.py tests/data/satnogs-219992` with
/// `pip install satnogs-decoders==1.131.0` (command in the script). SatNOGS's fields come in
/// the spec's order, so each maps to ours by position (the flag bits by name above), and
/// the raw flag bytes we keep must be SatNOGS's bits read MSB-first.
#[test]
fn val_beacons_agree_with_satnogs_decoders() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data");
    let reference: Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("satnogs-decoders-219992.json")).unwrap(),
    )
    .unwrap();
    let frames = reference["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 6);
    let (mut beacons, mut extended) = (0, 0);
    for want in frames {
        let file = want["file"].as_str().unwrap();
        let raw = std::fs::read(root.join("satnogs-219992").join(file)).unwrap();
        let got = decode_frame(&raw).unwrap_or_else(|e| panic!("{file}: {}", e.reason));
        let (source, destination, ours) = match &got {
            Decoded::ExtendedBeacon {
                source,
                destination,
                fields,
                ..
            }
            | Decoded::AllZeroSensors {
                source,
                destination,
                fields,
            }
            | Decoded::Beacon {
                source,
                destination,
                fields,
            } => (source, destination, fields),
        };
        assert_eq!(
            *source,
            format!(
                "{}-{}",
                want["source"].as_str().unwrap(),
                want["source_ssid"]
            ),
            "{file}"
        );
        assert_eq!(destination, want["destination"].as_str().unwrap(), "{file}");
        let theirs = want["body"].as_object().unwrap();
        let theirs: Vec<(&String, &Value)> = theirs.iter().collect();
        let same = |name: &str, ours_name: &str, v: &Value| {
            let a = ours.get(ours_name).and_then(Value::as_f64);
            assert_eq!(a, v.as_f64(), "{file}: SatNOGS {name} vs our {ours_name}");
        };
        match want["body_type"].as_str().unwrap() {
            "Beacon" => {
                beacons += 1;
                assert!(matches!(got, Decoded::Beacon { .. }), "{file}");
                let bits: std::collections::BTreeMap<&str, &str> =
                    SATNOGS_FLAG_NAMES.into_iter().collect();
                for (name, v) in &theirs {
                    let ours_name = bits.get(name.as_str()).copied().unwrap_or_else(|| {
                        SATNOGS_BEACON_ORDER
                            .iter()
                            .position(|n| n == name)
                            .and_then(|i| BEACON_PLAIN_ORDER.get(i))
                            .copied()
                            .unwrap_or_else(|| panic!("SatNOGS field {name} unmapped"))
                    });
                    same(name, ours_name, v);
                }
                // Our raw bytes are SatNOGS's flag bits, first bit most significant.
                let byte = |names: &[&str]| -> i64 {
                    names
                        .iter()
                        .map(|n| want["body"][*n].as_i64().unwrap())
                        .fold(0, |acc, b| acc << 1 | b)
                };
                let names: Vec<&str> = SATNOGS_FLAG_NAMES.iter().map(|(t, _)| *t).collect();
                assert_eq!(int(ours, "pss_flags1"), byte(&names[0..8]), "{file}");
                assert_eq!(int(ours, "pss_flags2"), byte(&names[8..16]), "{file}");
                assert_eq!(
                    int(ours, "pss_flags3"),
                    want["body"]["reserved0"].as_i64().unwrap() << 1
                        | want["body"]["charger"].as_i64().unwrap(),
                    "{file}"
                );
                assert_eq!(theirs.len(), BEACON_FIELDS.len() - 3 + 18, "{file}");
            }
            "Extendedbeacon" => {
                extended += 1;
                assert_eq!(theirs.len(), EXTENDED_FIELDS.len(), "{file}");
                for (name, v) in &theirs {
                    let i = SATNOGS_EXTENDED_ORDER
                        .iter()
                        .position(|n| n == name)
                        .unwrap_or_else(|| panic!("SatNOGS field {name} unmapped"));
                    same(name, EXTENDED_FIELDS[i].name, v);
                }
            }
            other => panic!("{file}: SatNOGS body {other}"),
        }
    }
    assert_eq!((beacons, extended), (3, 3));
}

/// SatNOGS's beacon fields other than the flag bits, in struct order (= the spec's).
const SATNOGS_BEACON_ORDER: [&str; 33] = [
    "usb1",
    "usb2",
    "usb3",
    "isb1",
    "isb2",
    "isb3",
    "iab",
    "ich1",
    "ich2",
    "ich3",
    "ich4",
    "t1_pw",
    "t2_pw",
    "t3_pw",
    "t4_pw",
    "reserved1",
    "uab",
    "reg_tel_id",
    "pss_time",
    "pss_nres",
    "psdd_fl",
    "t_amp",
    "t_uhf",
    "rssirx",
    "rssiidle",
    "pf",
    "pb",
    "uhf_nres",
    "uhf_fl",
    "uhf_time",
    "uptime",
    "current",
    "uuhf",
];

/// Our beacon fields other than the raw flag bytes, in table order.
const BEACON_PLAIN_ORDER: [&str; 33] = [
    "solar_panel1_voltage_mV",
    "solar_panel2_voltage_mV",
    "solar_panel3_voltage_mV",
    "solar_panel1_current_mA",
    "solar_panel2_current_mA",
    "solar_panel3_current_mA",
    "battery_current_mA",
    "channel1_current_mA",
    "channel2_current_mA",
    "channel3_current_mA",
    "channel4_current_mA",
    "battery_temp1_degC",
    "battery_temp2_degC",
    "battery_temp3_degC",
    "battery_temp4_degC",
    "reserved1",
    "battery_voltage_mV",
    "pss_telemetry_number",
    "pss_time_s",
    "pss_reset_count",
    "pss_status_flags",
    "uhf_amp_temp_degC",
    "uhf_temp_degC",
    "rssi_rx_dBm",
    "rssi_idle_dBm",
    "forward_power_dBm",
    "reflected_power_dBm",
    "uhf_reset_count",
    "uhf_status_flags",
    "uhf_time_s",
    "uptime_s",
    "uhf_current_mA",
    "uhf_voltage_mV",
];

/// SatNOGS's extended-beacon fields in struct order (= the spec's, = `EXTENDED_FIELDS`).
const SATNOGS_EXTENDED_ORDER: [&str; 37] = [
    "t_mb",
    "mx",
    "my",
    "mz",
    "vx",
    "vy",
    "vz",
    "nres",
    "rcon",
    "fl",
    "time",
    "payload_flags",
    "timesend",
    "t_plate",
    "t_cpu",
    "cursens1",
    "cursens2",
    "nrst",
    "timerst",
    "ch1rate",
    "ch2rate",
    "ch3rate",
    "ch4rate",
    "ch5rate",
    "ch6rate",
    "ptrend1",
    "ptrcrt1",
    "ptrend2",
    "ptrcrt2",
    "ptrend3",
    "ptrcrt3",
    "lastevent_ch1_1",
    "lastevent_ch1_2",
    "lastevent_ch1_3",
    "lastevent_ch2_1",
    "lastevent_ch2_2",
    "lastevent_ch2_3",
];

/// Deterministic LCG (Knuth MMIX constants); no rand crate.
struct Lcg(u64);
impl Lcg {
    fn next_u32(&mut self) -> u32 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 32) as u32
    }
    fn below(&mut self, n: usize) -> usize {
        self.next_u32() as usize % n.max(1)
    }
    fn byte(&mut self) -> u8 {
        (self.next_u32() >> 24) as u8
    }
    fn bytes(&mut self, len: usize) -> Vec<u8> {
        (0..len).map(|_| self.byte()).collect()
    }
    fn pick_from(&mut self, alphabet: &[u8], len: usize) -> Vec<u8> {
        (0..len)
            .map(|_| {
                alphabet
                    .get(self.below(alphabet.len()))
                    .copied()
                    .unwrap_or(0)
            })
            .collect()
    }
}

#[test]
fn real_frame_lengths_match_spec() {
    let lengths: Vec<usize> = real_frames().iter().map(Vec::len).collect();
    assert_eq!(lengths, [105, 105, 90, 90, 105, 90]);
}

#[test]
fn field_tables_are_contiguous_and_sum_to_body_length() {
    for (table, len) in [
        (BEACON_FIELDS, BEACON_BODY_LEN),
        (EXTENDED_FIELDS, EXTENDED_BODY_LEN),
    ] {
        let mut next = 0;
        for field in table {
            assert_eq!(field.offset, next, "{}", field.name);
            next += field.ty.size();
        }
        assert_eq!(next, len);
    }
}

#[test]
fn real_frames_decode_to_three_beacons_and_three_all_zero() {
    let decoded: Vec<Decoded> = real_frames()
        .iter()
        .map(|f| decode_frame(f).expect("real frame decodes"))
        .collect();
    let kinds: Vec<&str> = decoded
        .iter()
        .map(|d| match d {
            Decoded::ExtendedBeacon { .. } => "extended",
            Decoded::AllZeroSensors { .. } => "zero",
            Decoded::Beacon { .. } => "beacon",
        })
        .collect();
    assert_eq!(
        kinds,
        ["zero", "zero", "beacon", "beacon", "zero", "beacon"]
    );
    for d in &decoded {
        let (Decoded::AllZeroSensors {
            source,
            destination,
            ..
        }
        | Decoded::Beacon {
            source,
            destination,
            ..
        }
        | Decoded::ExtendedBeacon {
            source,
            destination,
            ..
        }) = d;
        assert_eq!(source, "RS13S-1");
        assert_eq!(destination, "R2ANF");
    }
    // Spec §5 / §6.10: every extended-beacon field is 0 / 0.0.
    for i in [0, 1, 4] {
        let fields = fields_of(&decoded[i]);
        assert_eq!(fields.len(), EXTENDED_FIELDS.len());
        for (name, value) in fields {
            assert_eq!(value.as_f64(), Some(0.0), "{name}");
        }
    }
}

#[test]
fn beacon_values_match_spec_section_5() {
    let frames = real_frames();
    let beacons: Vec<Decoded> = [2, 3, 5]
        .iter()
        .map(|&i| decode_frame(&frames[i]).expect("beacon decodes"))
        .collect();
    // (field, [A, B, C]) from the spec §5 table.
    let expected: &[(&str, [i64; 3])] = &[
        ("solar_panel1_voltage_mV", [5337, 5414, 5321]),
        ("solar_panel2_voltage_mV", [5339, 4681, 5176]),
        ("solar_panel3_voltage_mV", [3306, 2386, 1233]),
        ("solar_panel1_current_mA", [37, 60, 137]),
        ("solar_panel2_current_mA", [2, 2, 0]),
        ("solar_panel3_current_mA", [149, 142, 1160]),
        ("battery_current_mA", [35, 27, 36]),
        ("channel1_current_mA", [0, 1, 0]),
        ("channel2_current_mA", [4, 0, 0]),
        ("channel3_current_mA", [0, 2, 2]),
        ("channel4_current_mA", [0, 0, 1]),
        ("battery_temp1_degC", [4, 4, 5]),
        ("battery_temp2_degC", [4, 4, 5]),
        ("battery_temp3_degC", [4, 4, 5]),
        ("battery_temp4_degC", [4, 4, 5]),
        ("pss_flags1", [0x00; 3]),
        ("pss_flags2", [0x20; 3]),
        ("pss_flags3", [0x00; 3]),
        ("reserved1", [0; 3]),
        ("battery_voltage_mV", [7963, 7956, 7956]),
        ("pss_telemetry_number", [9851, 9881, 9971]),
        ("pss_time_s", [1528367675, 1528367705, 1528367795]),
        ("pss_reset_count", [232; 3]),
        ("pss_status_flags", [4; 3]),
        ("uhf_amp_temp_degC", [5, 5, 6]),
        ("uhf_temp_degC", [5, 5, 6]),
        ("rssi_rx_dBm", [-114, -122, -123]),
        ("rssi_idle_dBm", [-127, -126, -126]),
        ("forward_power_dBm", [31; 3]),
        ("reflected_power_dBm", [14, 14, 15]),
        ("uhf_reset_count", [104; 3]),
        ("uhf_status_flags", [14; 3]),
        ("uhf_time_s", [1528367676, 1528367706, 1528367796]),
        ("uptime_s", [9840, 9870, 9960]),
        ("uhf_current_mA", [28, 28, 29]),
        ("uhf_voltage_mV", [8003, 8003, 8008]),
    ];
    assert_eq!(expected.len(), BEACON_FIELDS.len());
    for (b, beacon) in beacons.iter().enumerate() {
        let fields = fields_of(beacon);
        for (name, values) in expected {
            assert_eq!(int(fields, name), values[b], "beacon {b} {name}");
        }
        // §3.1: 0x20 in byte 31 is channel2_on (MSB-first, as SatNOGS); all else false.
        for &(name, _, _) in BEACON_FLAGS {
            let want = i64::from(name == "channel2_on");
            assert_eq!(int(fields, name), want, "beacon {b} flag {name}");
        }
        assert_eq!(int(fields, "reserved0"), 0);
        assert_eq!(
            fields.len(),
            BEACON_FIELDS.len() + BEACON_FLAGS.len() + 1,
            "no other fields"
        );
        // §5 consistency: uhf_time_s - pss_time_s == 1.
        assert_eq!(int(fields, "uhf_time_s") - int(fields, "pss_time_s"), 1);
    }
    // §5 consistency: counters grow by the reception interval (30 s, then 90 s).
    for (from, to, dt) in [(0, 1, 30), (1, 2, 90)] {
        for name in ["uptime_s", "pss_telemetry_number", "pss_time_s"] {
            let a = int(fields_of(&beacons[from]), name);
            let b = int(fields_of(&beacons[to]), name);
            assert_eq!(b - a, dt, "{name}");
        }
    }
}

#[test]
fn decoded_serializes_with_kind_tag() {
    let frames = real_frames();
    let beacon =
        serde_json::to_value(decode_frame(&frames[2]).expect("decodes")).expect("serializes");
    assert_eq!(beacon["kind"], "beacon");
    assert_eq!(beacon["source"], "RS13S-1");
    assert_eq!(beacon["fields"]["battery_voltage_mV"], 7963);
    let zero =
        serde_json::to_value(decode_frame(&frames[0]).expect("decodes")).expect("serializes");
    assert_eq!(zero["kind"], "all_zero_sensors");
    let frame = encode_extended_beacon("RS13S-1", "R2ANF", [1.0; 3], [0.5; 3], 7);
    let ext = serde_json::to_value(decode_frame(&frame).expect("decodes")).expect("serializes");
    assert_eq!(ext["kind"], "extended_beacon");
    assert_eq!(ext["mag_nt"][0], 1.0);
    let error = serde_json::to_value(FrameError::new(3, "x")).expect("serializes");
    assert_eq!(error, serde_json::json!({"byte": 3, "reason": "x"}));
}

#[test]
fn encoded_extended_beacon_round_trips() {
    let mag = [12345.5_f32, -23456.25, 0.125];
    let ang = [1.5_f32, -0.03125, 720.0];
    let frame = encode_extended_beacon("RS14S-3", "R2ANF", mag, ang, 1_534_945_612);
    assert_eq!(frame.len(), 105);
    // Same AX.25 header and info header as the real frames, except the source callsign.
    let real = hex(FRAME_13_46_52);
    assert_eq!(frame.get(..7), real.get(..7));
    assert_eq!(frame.get(14..24), real.get(14..24));
    match decode_frame(&frame) {
        Ok(Decoded::ExtendedBeacon {
            source,
            destination,
            mag_nt,
            ang_vel_dps,
            telemetry_time_s,
            fields,
        }) => {
            assert_eq!(source, "RS14S-3");
            assert_eq!(destination, "R2ANF");
            assert_eq!(mag_nt, mag.map(f64::from));
            assert_eq!(ang_vel_dps, ang.map(f64::from));
            assert_eq!(telemetry_time_s, 1_534_945_612);
            assert_eq!(fields["mag_x_nT"].as_f64(), Some(12345.5));
            assert_eq!(fields["ang_vel_z_dps"].as_f64(), Some(720.0));
            assert_eq!(int(&fields, "telemetry_time_s"), 1_534_945_612);
            assert_eq!(int(&fields, "board_temp_degC"), 0);
            assert_eq!(int(&fields, "last_event_ch2_3"), 0);
        }
        other => panic!("unexpected {other:?}"),
    }
    // The real source address encodes byte-for-byte like the data files.
    let frame = encode_extended_beacon("RS13S-1", "R2ANF", [0.0; 3], [0.0; 3], 0);
    assert_eq!(frame, real);
    // A negative time and a lone non-zero axis still make a sample.
    let frame = encode_extended_beacon("RS13S-1", "R2ANF", [0.0; 3], [0.0, 0.0, -1e-3], -5);
    assert!(matches!(
        decode_frame(&frame),
        Ok(Decoded::ExtendedBeacon {
            telemetry_time_s: -5,
            ..
        })
    ));
}

#[test]
fn encode_address_is_best_effort() {
    let frame = encode_extended_beacon("rs13s-1", "r2anf-0", [1.0; 3], [0.0; 3], 0);
    let frame2 = encode_extended_beacon("RS13S-1", "R2ANF", [1.0; 3], [0.0; 3], 0);
    assert_eq!(frame, frame2);
    let frame = encode_extended_beacon("TOOLONGCALL-15", "X-99", [1.0; 3], [0.0; 3], 0);
    match decode_frame(&frame) {
        Ok(Decoded::ExtendedBeacon {
            source,
            destination,
            ..
        }) => {
            assert_eq!(source, "TOOLON-15");
            assert_eq!(destination, "X");
        }
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn non_finite_floats_are_errors_naming_the_field() {
    let cases = [
        (2, f32::NAN, "mag_x_nT is NaN"),
        (10, f32::INFINITY, "mag_z_nT is infinite"),
        (18, f32::NEG_INFINITY, "ang_vel_y_dps is infinite"),
    ];
    for (offset, value, reason) in cases {
        let mut frame = encode_extended_beacon("RS13S-1", "R2ANF", [1.0; 3], [1.0; 3], 0);
        frame[24 + offset..24 + offset + 4].copy_from_slice(&value.to_le_bytes());
        assert_eq!(
            decode_frame(&frame),
            Err(FrameError::new(24 + offset, reason))
        );
    }
}

#[test]
fn header_validation_errors() {
    let good = hex(FRAME_13_48_22);
    let patch = |at: usize, value: u8| {
        let mut f = good.clone();
        f[at] = value;
        decode_frame(&f).expect_err("must fail")
    };
    assert_eq!(patch(16, 0x18).reason, "unknown message id 0x4218");
    assert_eq!(patch(16, 0x18).byte, 16);
    assert_eq!(patch(6, 0x61).byte, 6); // destination extension bit set
    assert_eq!(patch(13, 0x62).byte, 13); // source extension bit clear (digipeaters)
    assert_eq!(patch(14, 0x10).byte, 14); // control
    assert_eq!(patch(15, 0xCF).byte, 15); // PID
    assert_eq!(patch(18, 0x03).byte, 18); // sender_addr
    assert_eq!(patch(20, 0x05).byte, 20); // receiver_addr
    assert_eq!(patch(22, 0x51).byte, 22); // body length of the other message
    assert_eq!(patch(2, 0x83).byte, 2); // callsign byte with bit 0 set
    assert_eq!(patch(3, 0x40).byte, 4); // space inside the callsign
    assert_eq!(patch(0, 0x5C).byte, 0); // '.' is not a callsign character
    let mut long = good.clone();
    long.push(0);
    assert_eq!(decode_frame(&long).expect_err("too long").byte, 90);
    let error = decode_frame(&[0; 10]).expect_err("short");
    assert_eq!(error.byte, 10);
    assert!(error.to_string().starts_with("byte 10: "));
}

#[test]
fn every_truncation_of_a_real_frame_is_an_error() {
    for frame in real_frames() {
        for len in 0..frame.len() {
            // Refused at a byte inside what was given, or at its end (where one was missing).
            let error =
                decode_frame(&frame[..len]).expect_err(&format!("a prefix of {len} bytes decoded"));
            assert!(error.byte <= len, "prefix {len}: {error}");
            assert!(
                error
                    .to_string()
                    .starts_with(&format!("byte {}: ", error.byte)),
                "{error}"
            );
        }
        assert!(decode_frame(&frame).is_ok());
    }
}

#[test]
fn random_garbage_never_panics() {
    let mut rng = Lcg(0x5EED_2199_9201);
    let formats = [
        FrameFormat::Ax25Hex,
        FrameFormat::Kiss,
        FrameFormat::Satnogs,
    ];
    let real = real_frames();
    for round in 0..3000 {
        let len = rng.below(240);
        let bytes = match round % 6 {
            0 => rng.bytes(len),
            1 => rng.pick_from(b"0123456789abcdefABCDEFxg #|\n\r\t-:TZ+.", len),
            2 => rng.pick_from(&[0xC0, 0xDB, 0xDC, 0xDD, 0x00, 0x01, 0xA4], len),
            3 => rng.pick_from(b"[]{},:\"frametsp0123456789abcdefTZnul -\n", len),
            4 => {
                // A real frame with a few bytes mutated: reaches the body decoders.
                let mut f = real[rng.below(real.len())].clone();
                for _ in 0..1 + rng.below(3) {
                    let at = rng.below(f.len());
                    f[at] = rng.byte();
                }
                f
            }
            _ => {
                let mut f = encode_extended_beacon("RS13S-1", "R2ANF", [1.0; 3], [2.0; 3], 3);
                for _ in 0..1 + rng.below(8) {
                    let at = 24 + rng.below(81);
                    f[at] = rng.byte();
                }
                f
            }
        };
        let _ = decode_frame(&bytes);
        for format in formats {
            if let Ok(frames) = split_frames(format, &bytes) {
                assert!(!frames.is_empty());
                for frame in frames {
                    let _ = decode_frame(&frame.bytes);
                }
            }
        }
    }
}
