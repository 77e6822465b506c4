//! KISS framing (the TNC protocol): FEND-delimited frames, a command byte, FESC escapes. The one
//! copy used by uploads (a stream of frames) and by uplinks (one frame for a TNC).

/// KISS frame end.
pub const FEND: u8 = 0xC0;
/// KISS frame escape.
pub const FESC: u8 = 0xDB;
/// KISS transposed frame end (after [`FESC`]).
pub const TFEND: u8 = 0xDC;
/// KISS transposed frame escape (after [`FESC`]).
pub const TFESC: u8 = 0xDD;
/// KISS command byte of a data frame on port 0.
pub const DATA_PORT0: u8 = 0x00;

/// KISS-wraps one frame: FEND, command byte 0x00 (data, port 0), the frame with FEND and FESC
/// escaped, FEND. KISS carries frames without FCS: the TNC computes it.
pub fn wrap(frame: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(frame.len() + 4);
    out.push(FEND);
    out.push(DATA_PORT0);
    for &b in frame {
        match b {
            FEND => out.extend_from_slice(&[FESC, TFEND]),
            FESC => out.extend_from_slice(&[FESC, TFESC]),
            _ => out.push(b),
        }
    }
    out.push(FEND);
    out
}

/// A FESC at `at` (index in the escaped bytes) followed by `next` (`None`: by the frame's end).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadEscape {
    pub at: usize,
    pub next: Option<u8>,
}

/// Undoes the escapes of the bytes between two FENDs.
pub fn unescape(escaped: &[u8]) -> Result<Vec<u8>, BadEscape> {
    let mut out = Vec::with_capacity(escaped.len());
    let mut iter = escaped.iter().enumerate();
    while let Some((i, &b)) = iter.next() {
        if b != FESC {
            out.push(b);
            continue;
        }
        match iter.next() {
            Some((_, &TFEND)) => out.push(FEND),
            Some((_, &TFESC)) => out.push(FESC),
            Some((_, &other)) => {
                return Err(BadEscape {
                    at: i,
                    next: Some(other),
                })
            }
            None => return Err(BadEscape { at: i, next: None }),
        }
    }
    Ok(out)
}

/// One KISS data frame, exactly (FEND, 0x00, escaped frame, FEND, nothing after): the frame, or
/// the byte offset at fault and why.
pub fn unwrap_one(bytes: &[u8]) -> Result<Vec<u8>, (usize, String)> {
    let end = bytes
        .iter()
        .skip(1)
        .position(|&b| b == FEND)
        .map(|p| p + 1)
        .ok_or((bytes.len(), "no closing FEND (truncated)".to_string()))?;
    if end < 2 || bytes.get(1) != Some(&DATA_PORT0) {
        return Err((
            1,
            format!(
                "command byte {:#04x}, expected 0x00 (data, port 0)",
                bytes.get(1).copied().unwrap_or(0)
            ),
        ));
    }
    let out = unescape(bytes.get(2..end).unwrap_or_default())
        .map_err(|e| (e.at + 2, "FESC not followed by TFEND or TFESC".to_string()))?;
    if end + 1 != bytes.len() {
        return Err((end + 1, "bytes after the closing FEND".into()));
    }
    Ok(out)
}
