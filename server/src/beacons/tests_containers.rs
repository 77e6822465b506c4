//! The frame containers the decoder reads (format names, KISS, AX.25 hex lines with their
//! timestamps, SatNOGS exports) against real and built frames.
#![allow(unused_imports)]
use super::tests::*;
use super::*;
use crate::radio::containers::{parse_hex, split_frames, FrameFormat, MAX_FRAMES};
use crate::radio::kiss::wrap as kiss_wrap;

#[test]
fn format_names_parse() {
    for format in [
        FrameFormat::Ax25Hex,
        FrameFormat::Kiss,
        FrameFormat::Satnogs,
    ] {
        assert_eq!(FrameFormat::parse(format.as_str()), Some(format));
    }
    assert_eq!(FrameFormat::parse("KISS"), None);
    assert_eq!(FrameFormat::parse(""), None);
}

#[test]
fn kiss_round_trips_frames_with_fend_and_fesc() {
    let mut frames = real_frames();
    frames.push(encode_extended_beacon(
        "RS13S-1",
        "R2ANF",
        [f32::from_le_bytes([0xC0, 0xDB, 0xC0, 0x41]), 2.0, 3.0],
        [f32::from_le_bytes([0xDB, 0xDB, 0xDC, 0x40]), 0.0, 0.0],
        i32::from_le_bytes([0xC0, 0xC0, 0xDD, 0x5B]),
    ));
    frames.push(vec![0xC0, 0xDB, 0xDC, 0xDD, 0xC0]);
    let mut stream = Vec::new();
    for frame in &frames {
        stream.extend(kiss_wrap(frame));
    }
    let wrapped = kiss_wrap(&[0xC0, 0xDB]);
    assert_eq!(wrapped, [0xC0, 0x00, 0xDB, 0xDC, 0xDB, 0xDD, 0xC0]);
    let split = split_frames(FrameFormat::Kiss, &stream).expect("splits");
    assert_eq!(split.len(), frames.len());
    for (i, (raw, frame)) in split.iter().zip(&frames).enumerate() {
        assert_eq!(raw.index, i);
        assert_eq!(&raw.bytes, frame);
        assert_eq!(raw.received, None);
    }
    assert_eq!(split[0].byte_offset, 2);
    assert_eq!(split[1].byte_offset, 105 + 3 + 2); // FEND 00 frame FEND, then FEND 00
    let decoded = decode_frame(&split[6].bytes).expect("decodes");
    assert!(matches!(decoded, Decoded::ExtendedBeacon { .. }));
}

#[test]
fn kiss_skips_other_commands_and_empty_frames() {
    let real = hex(FRAME_13_48_22);
    let mut stream = vec![0xC0, 0xC0, 0xC0, 0x01, 0x32, 0xC0]; // empty frames, TXDELAY
    stream.extend(kiss_wrap(&real));
    stream.extend([0x10, 0xA4, 0xC0]); // data frame on port 1
    stream.extend(kiss_wrap(&real));
    let split = split_frames(FrameFormat::Kiss, &stream).expect("splits");
    assert_eq!(split.len(), 2);
    assert_eq!(split[1].index, 1);
    assert!(split.iter().all(|f| f.bytes == real));
    // Only non-data commands: no frames at all.
    let none = |format, body: &[u8]| split_frames(format, body).expect_err("no frames").reason;
    assert_eq!(
        none(FrameFormat::Kiss, &[0xC0, 0x01, 0x05, 0xC0]),
        "upload holds no frames (kiss)"
    );
    assert_eq!(
        none(FrameFormat::Kiss, &[]),
        "upload holds no frames (kiss)"
    );
}

#[test]
fn kiss_bad_escape_names_the_byte() {
    let mut stream = kiss_wrap(&[0x11, 0x22]);
    let start = stream.len();
    stream.extend([0xC0, 0x00, 0xA4, 0x64, 0xDB, 0x41, 0x82, 0xC0]);
    let error = split_frames(FrameFormat::Kiss, &stream).expect_err("bad escape");
    assert_eq!(error.byte, Some(start + 4));
    assert_eq!(error.frame, Some(1));
    assert_eq!(error.line, None);
    assert!(error.reason.contains("0x41"), "{}", error.reason);
    assert!(error
        .to_string()
        .starts_with(&format!("byte {}, frame 1: ", start + 4)));
    // FESC right before FEND.
    let error = split_frames(FrameFormat::Kiss, &[0xC0, 0x00, 0xDB, 0xC0]).expect_err("bad");
    assert_eq!(error.byte, Some(2));
}

#[test]
fn kiss_truncated_last_frame() {
    let mut stream = kiss_wrap(&[1, 2, 3]);
    let start = stream.len();
    stream.extend([0xC0, 0x00, 0xA4, 0x64]);
    let error = split_frames(FrameFormat::Kiss, &stream).expect_err("truncated");
    assert_eq!(error.byte, Some(start + 1));
    assert!(error
        .reason
        .starts_with(&format!("truncated KISS frame at byte {}", start + 1)));
    // No FEND at all.
    let error = split_frames(FrameFormat::Kiss, &[0x00, 0x01]).expect_err("truncated");
    assert_eq!(error.byte, Some(0));
}

#[test]
fn ax25_hex_with_timestamps_and_comments() {
    let spaced: String = FRAME_13_48_52
        .as_bytes()
        .chunks(2)
        .map(|c| String::from_utf8_lossy(c).to_uppercase())
        .collect::<Vec<_>>()
        .join(" ");
    let text = format!(
        "# SatNOGS observation 219992\n\
         \n\
         2018-08-22T13:48:22Z {FRAME_13_48_22}\r\n\
         \t2018-08-22T13:48:52.250+00:00 | {spaced}\n\
         2018-08-22T15:50:22+02:00|{FRAME_13_50_22}\n\
         {FRAME_13_46_52}\n   \n\
         2018-08-22 13:49:22Z {FRAME_13_49_22}\n"
    );
    let frames = split_frames(FrameFormat::Ax25Hex, text.as_bytes()).expect("parses");
    assert_eq!(frames.len(), 5);
    let times: Vec<Option<String>> = frames
        .iter()
        .map(|f| f.received.map(|t| t.to_rfc3339()))
        .collect();
    assert_eq!(
        times,
        [
            Some("2018-08-22T13:48:22+00:00".to_string()),
            Some("2018-08-22T13:48:52.250+00:00".to_string()),
            Some("2018-08-22T13:50:22+00:00".to_string()),
            None,
            Some("2018-08-22T13:49:22+00:00".to_string()),
        ]
    );
    let expected = [
        FRAME_13_48_22,
        FRAME_13_48_52,
        FRAME_13_50_22,
        FRAME_13_46_52,
        FRAME_13_49_22,
    ];
    for (i, (frame, want)) in frames.iter().zip(expected).enumerate() {
        assert_eq!(frame.index, i);
        assert_eq!(frame.bytes, hex(want));
        assert!(decode_frame(&frame.bytes).is_ok());
    }
    // Offsets point at the first hex digit.
    let first = text.find(FRAME_13_48_22).expect("present");
    assert_eq!(frames[0].byte_offset, first);
    assert_eq!(
        text.as_bytes()
            .get(frames[1].byte_offset..frames[1].byte_offset + 2),
        Some(&b"A4"[..])
    );
}

#[test]
fn ax25_hex_errors_name_line_and_column() {
    let error = split_frames(FrameFormat::Ax25Hex, b"a464\n\na4 6g 82\n").expect_err("bad");
    assert_eq!(error.line, Some(3));
    assert_eq!(error.byte, Some(6 + 4));
    assert_eq!(error.frame, Some(1));
    assert_eq!(error.reason, "bad hex character 'g' at column 5");
    assert_eq!(
        error.to_string(),
        "line 3, byte 10, frame 1: bad hex character 'g' at column 5"
    );
    let error = split_frames(FrameFormat::Ax25Hex, b"a4 648\n").expect_err("odd");
    assert_eq!((error.line, error.byte), (Some(1), Some(5)));
    assert!(error.reason.contains("odd number of hex digits"));
    assert!(error.reason.ends_with("column 6"));
    let error = split_frames(FrameFormat::Ax25Hex, b"a4 6 4\n").expect_err("split byte");
    assert!(error.reason.ends_with("column 4"), "{}", error.reason);
    let error = split_frames(FrameFormat::Ax25Hex, b"2018-13-22T00:00:00Z a464\n").expect_err("ts");
    assert!(error.reason.starts_with("bad RFC 3339 timestamp"));
    assert_eq!(error.line, Some(1));
    let error = split_frames(FrameFormat::Ax25Hex, b"2018-08-22T00:00:00Z |\n").expect_err("");
    assert!(error.reason.contains("no hex frame"));
    for empty in [&b"# only a comment\n\n"[..], b""] {
        let e = split_frames(FrameFormat::Ax25Hex, empty).expect_err("no frames");
        assert_eq!(e.reason, "upload holds no frames (ax25-hex)");
    }
}

#[test]
fn satnogs_raw_data_file() {
    for frame in real_frames() {
        let split = split_frames(FrameFormat::Satnogs, &frame).expect("raw");
        assert_eq!(split.len(), 1);
        assert_eq!(split[0].bytes, frame);
        assert_eq!((split[0].index, split[0].byte_offset), (0, 0));
        assert_eq!(split[0].received, None);
    }
    let e = split_frames(FrameFormat::Satnogs, b"").expect_err("no frames");
    assert_eq!(e.reason, "upload holds no frames (satnogs)");
}

#[test]
fn satnogs_json_export() {
    let json = format!(
        " [\n  {{\"frame\": \"{}\", \"timestamp\": \"2018-08-22T13:48:22Z\", \"norad\": 43595}},\n  {{\"frame\": \"{FRAME_13_46_52}\", \"timestamp\": null}}\n]\n",
        FRAME_13_48_22.to_uppercase()
    );
    let frames = split_frames(FrameFormat::Satnogs, json.as_bytes()).expect("parses");
    assert_eq!(frames.len(), 2);
    assert_eq!(frames[0].bytes, hex(FRAME_13_48_22));
    assert_eq!(
        frames[0].received.map(|t| t.to_rfc3339()),
        Some("2018-08-22T13:48:22+00:00".to_string())
    );
    assert_eq!(frames[0].byte_offset, 5);
    assert_eq!(frames[1].bytes, hex(FRAME_13_46_52));
    assert_eq!(frames[1].received, None);
    let e = split_frames(FrameFormat::Satnogs, b"[]").expect_err("no frames");
    assert_eq!(e.reason, "upload holds no frames (satnogs)");
}

#[test]
fn satnogs_json_errors_name_the_index() {
    let cases: &[(&str, usize, &str)] = &[
        (
            r#"[{"frame":"a464"},{"timestamp":"2018-08-22T13:48:22Z"}]"#,
            1,
            "missing \"frame\"",
        ),
        (r#"[{"frame":"a464"},{"frame":12}]"#, 1, "not a string"),
        (r#"[{"frame":"a4x4"}]"#, 0, "bad hex character 'x'"),
        (r#"[{"frame":""}]"#, 0, "is empty"),
        (
            r#"[{"frame":"a4"},{"frame":"a4","timestamp":"yesterday"}]"#,
            1,
            "not RFC 3339",
        ),
        (r#"[{"frame":"a4"}, 7]"#, 1, "not an object"),
        (r#"[{"frame":"a4"},{"frame":"a4"]"#, 1, "bad JSON"),
        (r#"[{"frame":"a4"},,]"#, 1, "bad JSON"),
        (
            r#"[{"frame":"a4"} {"frame":"a4"}]"#,
            1,
            "expected ',' or ']'",
        ),
        (r#"[{"frame":"a4"},"#, 1, "unterminated"),
        (r#"[{"frame":"a4"}"#, 1, "unterminated"),
    ];
    for (json, index, needle) in cases {
        let error = split_frames(FrameFormat::Satnogs, json.as_bytes())
            .expect_err(&format!("{json} must fail"));
        assert_eq!(error.frame, Some(*index), "{json}: {error}");
        assert!(error.reason.contains(needle), "{json}: {error}");
        assert_eq!(error.line, Some(1));
        assert!(error.byte.is_some());
    }
    let error = split_frames(FrameFormat::Satnogs, b"[{\"frame\":\"a4\"}] x").expect_err("");
    assert_eq!(error.byte, Some(17));
    // A syntax error on a later line reports that line and its byte.
    let error = split_frames(
        FrameFormat::Satnogs,
        b"[\n{\"frame\":\"a4\"},\n{\"frame\" \"a4\"}]",
    )
    .expect_err("bad");
    assert_eq!((error.line, error.frame), (Some(3), Some(1)));
    assert_eq!(error.byte, Some(27));
}

#[test]
fn frame_limit_is_enforced() {
    let one = [0xC0, 0x00, 0x01, 0xC0];
    let stream: Vec<u8> = one.iter().copied().cycle().take(4 * MAX_FRAMES).collect();
    assert_eq!(
        split_frames(FrameFormat::Kiss, &stream).map(|f| f.len()),
        Ok(MAX_FRAMES)
    );
    let mut over = stream;
    over.extend(one);
    let error = split_frames(FrameFormat::Kiss, &over).expect_err("too many");
    assert_eq!(error.frame, Some(MAX_FRAMES));
    assert!(error.reason.contains("too many frames"));
}

/// `encode_beacon` is the inverse of the decoder for the fields it sets, flags included.
#[test]
fn an_encoded_housekeeping_beacon_decodes_to_its_values() {
    let frame = encode_beacon(
        "RS13S",
        "R2ANF",
        &[
            ("battery_voltage_mV", 6500.0),
            ("battery_temp2_degC", -12.0),
            ("uab_crit", 1.0),
            ("rssi_rx_dBm", -110.0),
        ],
    );
    assert_eq!(frame.len(), 90);
    let d = decode_frame(&frame).unwrap();
    assert!(matches!(d, Decoded::Beacon { .. }));
    let f = fields_of(&d);
    assert_eq!(int(f, "battery_voltage_mV"), 6500);
    assert_eq!(int(f, "battery_temp2_degC"), -12);
    assert_eq!(int(f, "rssi_rx_dBm"), -110);
    assert_eq!(int(f, "uab_crit"), 1);
    assert_eq!(int(f, "uab_min"), 0);
    assert!(field_names().any(|n| n == "uab_crit"));
    assert!(field_names().any(|n| n == "board_temp_degC"));
}
