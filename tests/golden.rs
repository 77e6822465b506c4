//! Golden vectors made outside the Rust code (`tests/tools/golden_vectors.py`, standard-library
//! Python from docs/uplink.md and the SPUTNIX schema alone; output in
//! `tests/data/golden_vectors.json`): the uplink package, its AX.25 and KISS frames, and a
//! 105-byte extended beacon with every field non-zero, compared byte for byte and value for
//! value.
use magops::beacons::{decode_frame, encode_extended_beacon, Decoded};
use magops::radio::package::{decode_any, Fields, Layer, Physical};
use magops::radio::{ax25, kiss, Callsign};
use serde_json::Value;

pub fn golden() -> Value {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tests/data/golden_vectors.json"
    );
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

pub fn hex_of(v: &Value) -> Vec<u8> {
    hex::decode(v.as_str().unwrap()).unwrap()
}

fn f64s(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

fn callsign(v: &Value) -> Callsign {
    let (call, ssid) = (v[0].as_str().unwrap(), v[1].as_u64().unwrap());
    Callsign::parse(&format!("{call}-{ssid}")).unwrap()
}

#[test]
fn uplink_package_ax25_and_kiss_are_the_documented_bytes() {
    let g = &golden()["uplink"];
    let i = &g["inputs"];
    let u32_of = |k: &str| u32::try_from(i[k].as_u64().unwrap()).unwrap();
    let fields = Fields::new(&Physical {
        norad_id: u32_of("norad_id"),
        sequence: u32_of("sequence"),
        created_unix_s: u32_of("created_unix_s"),
        valid_from_unix_s: u32_of("valid_from_unix_s"),
        valid_until_unix_s: u32_of("valid_until_unix_s"),
        k_omega: i["k_omega"].as_f64().unwrap(),
        k_a: i["k_a"].as_f64().unwrap(),
        mag_bias_nt: f64s(&i["mag_bias_nT"]),
        gyro_bias_dps: f64s(&i["gyro_bias_dps"]),
    })
    .unwrap();
    let package = fields.encode();
    assert_eq!(
        hex::encode(&package),
        g["package_hex"].as_str().unwrap(),
        "package"
    );
    let frame = ax25::ui_frame(
        &callsign(&i["satellite_callsign"]),
        &callsign(&i["station_callsign"]),
        &package,
    );
    assert_eq!(
        hex::encode(ax25::with_fcs(&frame)),
        g["ax25_hex"].as_str().unwrap(),
        "AX.25 frame with FCS"
    );
    assert_eq!(
        hex::encode(kiss::wrap(&frame)),
        g["kiss_hex"].as_str().unwrap(),
        "KISS frame"
    );
    // And back: each layer decodes to the script's field values.
    let want = &g["fields"];
    for (key, layer) in [
        ("package_hex", Layer::Package),
        ("ax25_hex", Layer::Ax25),
        ("kiss_hex", Layer::Kiss),
    ] {
        let d = decode_any(&hex_of(&g[key])).unwrap_or_else(|e| panic!("{key}: {e}"));
        assert_eq!(d.layer, layer);
        let f = &d.fields;
        assert_eq!(f.version, 1);
        assert_eq!(u64::from(f.norad_id), want["norad_id"].as_u64().unwrap());
        assert_eq!(u64::from(f.sequence), want["sequence"].as_u64().unwrap());
        assert_eq!(
            u64::from(f.created_unix_s),
            i["created_unix_s"].as_u64().unwrap()
        );
        assert_eq!(
            u64::from(f.valid_from_unix_s),
            i["valid_from_unix_s"].as_u64().unwrap()
        );
        assert_eq!(
            u64::from(f.valid_until_unix_s),
            i["valid_until_unix_s"].as_u64().unwrap()
        );
        assert_eq!(
            u64::from(f.k_omega.to_bits()),
            want["k_omega_f32_bits"].as_u64().unwrap()
        );
        assert_eq!(
            u64::from(f.k_a.to_bits()),
            want["k_a_f32_bits"].as_u64().unwrap()
        );
        assert_eq!(
            f.mag_bias_nt.map(i64::from),
            f64s(&want["mag_bias_nT"]).map(|v| v as i64)
        );
        assert_eq!(
            f.gyro_bias_mdps.map(i64::from),
            f64s(&want["gyro_bias_mdps"]).map(|v| v as i64)
        );
        if layer != Layer::Package {
            assert_eq!(d.source.as_deref(), Some("R2ANF-7"), "{key}");
            assert_eq!(d.destination.as_deref(), Some("RS13S"), "{key}");
        }
    }
}

fn fields_of(d: &Decoded) -> &serde_json::Map<String, Value> {
    match d {
        Decoded::ExtendedBeacon { fields, .. }
        | Decoded::AllZeroSensors { fields, .. }
        | Decoded::Beacon { fields, .. } => fields,
    }
}

/// Every field of the schema-built frame, by the doc's names, with its value: an offset, type or
/// byte-order error anywhere in the decoder shows here.
#[test]
fn extended_beacon_from_the_schema_decodes_field_by_field() {
    let g = &golden()["extended_beacon"];
    let frame = hex_of(&g["frame_hex"]);
    assert_eq!(frame.len(), 105);
    let d = decode_frame(&frame).unwrap();
    let Decoded::ExtendedBeacon {
        source,
        destination,
        mag_nt,
        ang_vel_dps,
        telemetry_time_s,
        fields,
    } = &d
    else {
        panic!("not a sample: {d:?}")
    };
    assert_eq!(
        (source.as_str(), destination.as_str()),
        ("RS13S-1", "R2ANF")
    );
    let want = g["fields"].as_object().unwrap();
    let w = |k: &str| want[k].as_f64().unwrap();
    assert_eq!(*mag_nt, [w("mag_x_nT"), w("mag_y_nT"), w("mag_z_nT")]);
    assert_eq!(
        *ang_vel_dps,
        [w("ang_vel_x_dps"), w("ang_vel_y_dps"), w("ang_vel_z_dps")]
    );
    assert_eq!(*telemetry_time_s as f64, w("telemetry_time_s"));
    assert_eq!(fields.len(), want.len(), "decoded {:?}", fields.keys());
    for (name, value) in want {
        let got = fields
            .get(name)
            .unwrap_or_else(|| panic!("{name} not decoded"));
        assert_eq!(
            got.as_f64(),
            value.as_f64(),
            "{name}: decoded {got}, the schema's frame holds {value}"
        );
    }
    assert!(fields_of(&d).values().all(|v| v.as_f64() != Some(0.0)));
}

/// The project's own frame builder writes the schema's bytes for the sensor fields.
#[test]
fn extended_beacon_encoder_writes_the_schema_bytes() {
    let g = &golden()["extended_beacon_sensors_only"];
    let f = &g["fields"];
    let v = |k: &str| f[k].as_f64().unwrap() as f32;
    let frame = encode_extended_beacon(
        "RS13S-1",
        "R2ANF",
        [v("mag_x_nT"), v("mag_y_nT"), v("mag_z_nT")],
        [v("ang_vel_x_dps"), v("ang_vel_y_dps"), v("ang_vel_z_dps")],
        i32::try_from(f["telemetry_time_s"].as_i64().unwrap()).unwrap(),
    );
    assert_eq!(hex::encode(frame), g["frame_hex"].as_str().unwrap());
}
