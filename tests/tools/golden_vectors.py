#!/usr/bin/env python3
"""Golden byte vectors made outside the Rust code, from the documents alone (Python standard
library only):

* the uplink package, its AX.25 UI frame with FCS and its KISS frame, for fixed inputs, from
  docs/uplink.md (the layout below is checked against the doc's package table);
* a 105-byte SiriusSat extended beacon (message 0x4217) with a distinct non-zero value in
  every field, from the SPUTNIX schema (/work/shared/data/siriussat/aUHF_msgid.json, packet
  16919: bit offsets, lengths, types), framed as docs/siriussat-beacons.md §1–2 says; the
  field names are the doc's §4 table, whose offsets and types are checked against the schema;
* a second extended beacon with only the magnetometer, angular-velocity and telemetry-time
  fields set (what the project's test/demo encoder writes).

The Rust tests (tests/golden.rs in the `api` test binary, tests/cli.rs) compare byte for byte
and value for value. Regenerate from the repository root:

    python3 tests/tools/golden_vectors.py ../shared/data/siriussat/aUHF_msgid.json \
        > tests/data/golden_vectors.json
"""
import binascii
import json
import re
import struct
import sys

ROOT = __file__.rsplit("/tests/tools/", 1)[0]


def crc16_x25(data):
    """CRC-16/X.25: poly 0x1021 reflected (0x8408), init 0xFFFF, xorout 0xFFFF."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc ^ 0xFFFF


def crc32_iso_hdlc(data):
    """CRC-32/ISO-HDLC (zlib's): poly 0x04C11DB7 reflected, init and xorout 0xFFFFFFFF."""
    return binascii.crc32(data) & 0xFFFFFFFF


assert crc16_x25(b"123456789") == 0x906E
assert crc32_iso_hdlc(b"123456789") == 0xCBF43926


def address(call, ssid, last):
    """docs/uplink.md: each character shifted left one bit, space-padded to 6, then the SSID
    byte 0x60 | SSID<<1, bit 0 set on the last address."""
    assert 1 <= len(call) <= 6 and 0 <= ssid <= 15
    return bytes(c << 1 for c in call.ljust(6).encode("ascii")) + bytes(
        [0x60 | ssid << 1 | (1 if last else 0)]
    )


def kiss(frame):
    """FEND, command 0x00, the frame with 0xC0 -> DB DC and 0xDB -> DB DD, FEND."""
    body = frame.replace(b"\xdb", b"\xdb\xdd").replace(b"\xc0", b"\xdb\xdc")
    return b"\xc0\x00" + body + b"\xc0"


# The package layout of docs/uplink.md, "The package: 50 bytes, little-endian".
PACKAGE = [
    (0, 4, "bytes", "magic"),
    (4, 1, "u8", "format version"),
    (5, 1, "u8", "reserved"),
    (6, 4, "u32", "NORAD id"),
    (10, 4, "u32", "sequence"),
    (14, 4, "u32", "created"),
    (18, 4, "u32", "valid from"),
    (22, 4, "u32", "valid until"),
    (26, 4, "f32", "`k_ω`"),
    (30, 4, "f32", "`k_a`"),
    (34, 6, "3 × i16", "`ΔB` x, y, z"),
    (40, 6, "3 × i16", "`Δω` x, y, z"),
    (46, 4, "u32", "CRC"),
]


def check_against_doc_table():
    doc = open(f"{ROOT}/docs/uplink.md", encoding="utf-8").read()
    section = doc.split("## The package", 1)[1].split("\n## ", 1)[0]
    rows = [
        [c.strip() for c in line.strip("|").split("|")]
        for line in section.splitlines()
        if re.match(r"\|\s*\d", line)
    ]
    got = [(int(r[0]), int(r[1]), r[2], r[3]) for r in rows]
    assert got == PACKAGE, f"docs/uplink.md's table changed: {got}"


def uplink(inputs):
    """The package, the AX.25 frame with FCS and the KISS frame for `inputs`. The biases are
    rounded to the nearest count (1 nT, 0.001 deg/s); no input here is at a half count."""
    mag = [round(v) for v in inputs["mag_bias_nT"]]
    gyro = [round(v * 1000) for v in inputs["gyro_bias_dps"]]
    for v, x in zip(mag + gyro, inputs["mag_bias_nT"] + [g * 1000 for g in inputs["gyro_bias_dps"]]):
        assert abs(abs(v - x) - 0.5) > 1e-6 and -32767 <= v <= 32767
    body = b"MGUP" + struct.pack(
        "<BBIIIIIff3h3h",
        1,
        0,
        inputs["norad_id"],
        inputs["sequence"],
        inputs["created_unix_s"],
        inputs["valid_from_unix_s"],
        inputs["valid_until_unix_s"],
        inputs["k_omega"],
        inputs["k_a"],
        *mag,
        *gyro,
    )
    assert len(body) == 46
    package = body + struct.pack("<I", crc32_iso_hdlc(body))
    dest, dest_ssid = inputs["satellite_callsign"]
    src, src_ssid = inputs["station_callsign"]
    frame = address(dest, dest_ssid, False) + address(src, src_ssid, True) + b"\x03\xf0" + package
    ax25 = frame + struct.pack("<H", crc16_x25(frame))
    assert b"\xc0" in frame and b"\xdb" in frame, "the inputs must exercise the KISS escapes"
    return {
        "inputs": inputs,
        "fields": {
            "norad_id": inputs["norad_id"],
            "sequence": inputs["sequence"],
            "mag_bias_nT": mag,
            "gyro_bias_mdps": gyro,
            "k_omega_f32_bits": struct.unpack("<I", struct.pack("<f", inputs["k_omega"]))[0],
            "k_a_f32_bits": struct.unpack("<I", struct.pack("<f", inputs["k_a"]))[0],
            "crc32": crc32_iso_hdlc(body),
            "fcs": crc16_x25(frame),
        },
        "package_hex": package.hex(),
        "ax25_hex": ax25.hex(),
        "kiss_hex": kiss(frame).hex(),
    }


SCHEMA_TYPES = {("int", 8): "b", ("int", 16): "h", ("int", 32): "i", ("uint", 8): "B",
                ("uint", 16): "H", ("uint", 32): "I", ("float", 32): "f"}
DOC_TYPES = {"i8": "b", "i16": "h", "i32": "i", "u8": "B", "u16": "H", "u32": "I", "f32": "f"}


def doc_fields():
    """(offset, size, struct code, field name, schema name) of docs/siriussat-beacons.md §4."""
    doc = open(f"{ROOT}/docs/siriussat-beacons.md", encoding="utf-8").read()
    section = doc.split("## 4.", 1)[1].split("\n## ", 1)[0]
    out = []
    for line in section.splitlines():
        c = [x.strip() for x in line.strip().strip("|").split("|")]
        if len(c) >= 6 and c[0].isdigit():
            out.append((int(c[0]), int(c[1]), DOC_TYPES[c[2]], c[3].strip("`"), c[5]))
    return out


def extended_beacon(schema_path, values):
    schema = json.load(open(schema_path, encoding="utf-8"))
    packet = next(p for p in schema["Device"]["Packet"] if p["PacId"] == "16919")
    body_len = int(packet["DataLen"])
    assert body_len == 81
    schema_fields = []
    for f in packet["Field"]:
        bit, bits = int(f["FldOffset"]), int(f["FldLen"])
        assert bit % 8 == 0 and f["FldByteOrder"] == "LE", f
        schema_fields.append((bit // 8, bits // 8, SCHEMA_TYPES[(f["FldType"], bits)], f["FldName"]))
    docs = doc_fields()
    assert [d[:3] + (d[4],) for d in docs] == schema_fields, "doc §4 and the schema disagree"
    body = bytearray(body_len)
    expected = {}
    for (offset, size, code, _schema_name), (*_, name, _) in zip(schema_fields, docs):
        v = values.get(name, 0)
        struct.pack_into("<" + code, body, offset, v)
        expected[name] = v
    assert sum(d[1] for d in docs) == body_len
    header = struct.pack("<HHHH", 0x4217, 2, 1, body_len)
    frame = address("R2ANF", 0, False) + address("RS13S", 1, True) + b"\x00\xf0" + header + bytes(body)
    assert len(frame) == 105
    return {"frame_hex": frame.hex(), "fields": expected}


def main():
    check_against_doc_table()
    out = {
        "generator": "tests/tools/golden_vectors.py (see its docstring for the command)",
        "uplink": uplink(
            {
                "norad_id": 43595,
                # 0x0000C0DB: puts both KISS specials (C0, DB) into the frame.
                "sequence": 0xC0DB,
                "created_unix_s": 1565085600,
                "valid_from_unix_s": 1565089200,
                "valid_until_unix_s": 1565172000,
                "k_omega": 123.456,
                "k_a": 0.789,
                "mag_bias_nT": [4980.4, -560.6, -4710.2],
                "gyro_bias_dps": [5.94, 1.72, -1.28],
                "satellite_callsign": ["RS13S", 0],
                "station_callsign": ["R2ANF", 7],
            }
        ),
    }
    # Distinct non-zero values: signed fields negative where the type allows, floats exact in
    # binary32, each integer different so that a swapped offset shows.
    full = {name: 1 + i for i, (*_, name, _) in enumerate(doc_fields())}
    full.update(
        {
            "board_temp_degC": -17,
            "mag_x_nT": 12345.5,
            "mag_y_nT": -23456.25,
            "mag_z_nT": 34567.75,
            "ang_vel_x_dps": 1.5,
            "ang_vel_y_dps": -2.25,
            "ang_vel_z_dps": 3.125,
            "telemetry_time_s": 1565085600,
            "payload_telemetry_time_s": -1565085601,
            "payload_board_temp_raw": -300,
            "payload_cpu_temp_raw": 4500,
            "payload_current1_raw": 0xBEEF,
            "payload_current2_raw": 0x1234,
            "payload_reset_time_s": 1565000000,
            "ch1_count_rate": 0xFFFE,
        }
    )
    sensors = {
        "mag_x_nT": 12345.5,
        "mag_y_nT": -23456.25,
        "mag_z_nT": 34567.75,
        "ang_vel_x_dps": 1.5,
        "ang_vel_y_dps": -2.25,
        "ang_vel_z_dps": 3.125,
        "telemetry_time_s": 1565085600,
    }
    out["extended_beacon"] = extended_beacon(sys.argv[1], full)
    out["extended_beacon_sensors_only"] = extended_beacon(sys.argv[1], sensors)
    json.dump(out, sys.stdout, indent=1, ensure_ascii=False)
    print()


if __name__ == "__main__":
    main()
