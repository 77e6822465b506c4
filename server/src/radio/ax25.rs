//! AX.25 addresses and frames: one validated [`Callsign`] with its 7-byte encoding and its
//! strict decoder, the UI frame of an uplink and the frame check sequence (CRC-16/X.25).
use crc::{Crc, CRC_16_IBM_SDLC};
use std::fmt;

/// CRC-16/X.25 (= IBM-SDLC), the AX.25 frame check sequence.
pub const FCS: Crc<u16> = Crc::<u16>::new(&CRC_16_IBM_SDLC);
/// Length of one encoded address [bytes].
pub const ADDRESS_LEN: usize = 7;
/// Control byte of a UI frame.
pub const CONTROL_UI: u8 = 0x03;
/// PID: no layer 3.
pub const PID_NO_LAYER3: u8 = 0xF0;
/// Most characters of a callsign.
pub const CALLSIGN_MAX: usize = 6;
/// Largest SSID.
pub const SSID_MAX: u8 = 15;

/// An amateur-radio address: 1–6 uppercase letters or digits and an SSID 0–15, written
/// `CALL` or `CALL-SSID`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Callsign {
    call: String,
    ssid: u8,
}

impl Callsign {
    /// Parses `CALL` or `CALL-SSID` strictly (letters are uppercased; anything else that is not
    /// 1–6 letters or digits with an SSID 0–15 is refused, saying why).
    pub fn parse(text: &str) -> Result<Self, String> {
        let text = text.trim();
        let (call, ssid) = match text.split_once('-') {
            Some((c, s)) => {
                let ssid = s
                    .parse::<u8>()
                    .ok()
                    .filter(|&n| n <= SSID_MAX)
                    .ok_or_else(|| format!("callsign `{text}`: the SSID must be 0–{SSID_MAX}"))?;
                (c, ssid)
            }
            None => (text, 0),
        };
        let call = call.to_ascii_uppercase();
        if call.is_empty()
            || call.len() > CALLSIGN_MAX
            || !call
                .bytes()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit())
        {
            return Err(format!(
                "callsign `{text}` must be 1–{CALLSIGN_MAX} letters or digits, with an optional -SSID"
            ));
        }
        Ok(Self { call, ssid })
    }

    /// Best effort, never fails (for test and demo frames): uppercased, characters other than
    /// letters and digits dropped, cut to 6 characters; an SSID that is not 0–15 becomes 0.
    pub fn lenient(text: &str) -> Self {
        let (call, ssid) = match text.rsplit_once('-') {
            Some((call, ssid)) => (call, ssid.parse::<u8>().ok().filter(|&s| s <= SSID_MAX)),
            None => (text, Some(0)),
        };
        let call = call
            .bytes()
            .map(|b| b.to_ascii_uppercase())
            .filter(|b| b.is_ascii_uppercase() || b.is_ascii_digit())
            .take(CALLSIGN_MAX)
            .map(char::from)
            .collect();
        Self {
            call,
            ssid: ssid.unwrap_or(0),
        }
    }

    /// The callsign without its SSID.
    pub fn base(&self) -> &str {
        &self.call
    }

    /// The 7-byte address: characters shifted left by one and padded with spaces, then the SSID
    /// byte (reserved bits 5–6 set, C/H 0, extension bit = `last`).
    pub fn encode(&self, last: bool) -> [u8; ADDRESS_LEN] {
        let mut out = [b' ' << 1; ADDRESS_LEN];
        for (o, c) in out.iter_mut().zip(self.call.bytes()) {
            *o = c << 1;
        }
        out[6] = 0x60 | (self.ssid << 1) | u8::from(last);
        out
    }

    /// Decodes the 7-byte address at `start` of `frame` strictly (spec §1 of
    /// docs/siriussat-beacons.md): shifted uppercase letters and digits padded with trailing
    /// spaces, bit 0 clear, the extension bit equal to `last`. The error is the frame offset at
    /// fault and why.
    pub fn decode(frame: &[u8], start: usize, last: bool) -> Result<Self, (usize, String)> {
        let what = if last { "source" } else { "destination" };
        let bytes = frame
            .get(start..start + ADDRESS_LEN)
            .ok_or_else(|| (frame.len(), format!("frame ends inside {what}")))?;
        let mut call = String::with_capacity(CALLSIGN_MAX);
        let mut padding = false;
        for (i, &b) in bytes.iter().take(CALLSIGN_MAX).enumerate() {
            let at = start + i;
            let c = b >> 1;
            if b & 1 != 0 {
                return Err((at, format!("{what} callsign byte 0x{b:02x} has bit 0 set")));
            }
            if c == b' ' {
                padding = true;
            } else if c.is_ascii_uppercase() || c.is_ascii_digit() {
                if padding {
                    return Err((at, format!("{what} callsign has a space inside")));
                }
                call.push(char::from(c));
            } else {
                return Err((
                    at,
                    format!("{what} callsign byte 0x{b:02x} is not a letter, digit or space"),
                ));
            }
        }
        if call.is_empty() {
            return Err((start, format!("{what} callsign is empty")));
        }
        let ssid_byte = bytes[CALLSIGN_MAX];
        if (ssid_byte & 1 == 1) != last {
            let reason = if last {
                "source address extension bit is 0: digipeater addresses are not supported"
            } else {
                "destination address extension bit is 1: the address field needs two addresses"
            };
            return Err((start + CALLSIGN_MAX, reason.into()));
        }
        Ok(Self {
            call,
            ssid: (ssid_byte >> 1) & 0x0F,
        })
    }
}

impl fmt::Display for Callsign {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.ssid == 0 {
            f.write_str(&self.call)
        } else {
            write!(f, "{}-{}", self.call, self.ssid)
        }
    }
}

/// The AX.25 UI frame from `source` (the station) to `destination` (the satellite), without FCS:
/// addresses, control 0x03, PID 0xF0, the information field.
pub fn ui_frame(destination: &Callsign, source: &Callsign, info: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(2 * ADDRESS_LEN + 2 + info.len() + 2);
    f.extend_from_slice(&destination.encode(false));
    f.extend_from_slice(&source.encode(true));
    f.push(CONTROL_UI);
    f.push(PID_NO_LAYER3);
    f.extend_from_slice(info);
    f
}

/// The frame with its FCS (CRC-16/X.25, low byte first), as sent on the air.
pub fn with_fcs(frame: &[u8]) -> Vec<u8> {
    let mut f = frame.to_vec();
    f.extend_from_slice(&FCS.checksum(frame).to_le_bytes());
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn callsigns_are_validated_and_round_trip() {
        for good in ["R2ANF", "rs13s-1", "X-15", "AB1234"] {
            let c = Callsign::parse(good).unwrap();
            let bytes = c.encode(true);
            assert_eq!(Callsign::decode(&bytes, 0, true).unwrap(), c);
        }
        assert_eq!(Callsign::parse("rs13s-1").unwrap().to_string(), "RS13S-1");
        let letters = " must be 1–6 letters or digits, with an optional -SSID";
        let ssid = ": the SSID must be 0–15";
        for (bad, why) in [
            ("", letters),
            ("TOOLONG", letters),
            ("R2-16", ssid),
            ("R2-x", ssid),
            ("R2 AN", letters),
            ("R2.AN", letters),
            ("-3", letters),
            // The uplink encoder used to take SSID 17 as 1; now it is refused.
            ("R2ANF-17", ssid),
        ] {
            let error = Callsign::parse(bad).expect_err(bad);
            assert_eq!(error, format!("callsign `{bad}`{why}"));
        }
    }
}
