//! How an upload carries AX.25 frames: hex text lines, a KISS stream, a SatNOGS `data_*` file
//! or a SatNOGS DB JSON export; [`split_frames`] cuts an upload into [`RawFrame`]s, naming the
//! line, byte and frame of anything wrong. What the frames carry is [`crate::beacons`]' business.
use super::kiss::{DATA_PORT0 as KISS_DATA_PORT0, FEND};
use chrono::{DateTime, Utc};
use serde_json::Value;

/// Most frames accepted in one upload.
pub const MAX_FRAMES: usize = 100_000;

// ---------------------------------------------------------------------------------------------
// Upload formats and errors
// ---------------------------------------------------------------------------------------------

/// How an upload carries frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFormat {
    /// Text, one AX.25 frame per line as hex (`"ax25-hex"`).
    Ax25Hex,
    /// A KISS byte stream (`"kiss"`).
    Kiss,
    /// A SatNOGS `data_*` file or a SatNOGS DB JSON export (`"satnogs"`).
    Satnogs,
}

impl FrameFormat {
    /// Parses the format name used by the API: `"ax25-hex"`, `"kiss"` or `"satnogs"`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "ax25-hex" => Some(Self::Ax25Hex),
            "kiss" => Some(Self::Kiss),
            "satnogs" => Some(Self::Satnogs),
            _ => None,
        }
    }

    /// The name [`FrameFormat::parse`] accepts.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Ax25Hex => "ax25-hex",
            Self::Kiss => "kiss",
            Self::Satnogs => "satnogs",
        }
    }
}

/// An error locating the problem in the upload: line (1-based, for text formats) and/or byte
/// offset (0-based) in the body, and the frame index (0-based) when known.
///
/// `Display` prefixes the reason with the location, e.g. `"line 3, byte 17, frame 2: ..."`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{reason}", location(.line, .byte, .frame))]
pub struct UploadError {
    /// 1-based line in the body (text formats).
    pub line: Option<usize>,
    /// 0-based byte offset in the body.
    pub byte: Option<usize>,
    /// 0-based index of the frame the problem belongs to.
    pub frame: Option<usize>,
    /// What is wrong.
    pub reason: String,
}

/// The `"line L, byte B, frame F: "` prefix of [`UploadError`]'s `Display` (empty if unknown).
fn location(line: &Option<usize>, byte: &Option<usize>, frame: &Option<usize>) -> String {
    let mut parts = Vec::new();
    if let Some(line) = line {
        parts.push(format!("line {line}"));
    }
    if let Some(byte) = byte {
        parts.push(format!("byte {byte}"));
    }
    if let Some(frame) = frame {
        parts.push(format!("frame {frame}"));
    }
    if parts.is_empty() {
        String::new()
    } else {
        format!("{}: ", parts.join(", "))
    }
}

/// One raw frame as found in the upload, with the reception time if the upload gives one.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawFrame {
    /// 0-based index of the frame in the upload.
    pub index: usize,
    /// Reception time given by the upload (ax25-hex timestamp or SatNOGS JSON `timestamp`).
    pub received: Option<DateTime<Utc>>,
    /// The AX.25 frame: no HDLC flags, no FCS (spec §1).
    pub bytes: Vec<u8>,
    /// 0-based offset in the body where the frame starts: the first hex digit (ax25-hex), the
    /// byte after the KISS command byte (kiss), the JSON array element or 0 (satnogs).
    pub byte_offset: usize,
}

/// Appends a frame, enforcing [`MAX_FRAMES`].
fn push_frame(
    frames: &mut Vec<RawFrame>,
    received: Option<DateTime<Utc>>,
    bytes: Vec<u8>,
    byte_offset: usize,
) -> Result<(), UploadError> {
    if frames.len() >= MAX_FRAMES {
        return Err(UploadError {
            line: None,
            byte: Some(byte_offset),
            frame: Some(frames.len()),
            reason: format!("too many frames: at most {MAX_FRAMES} per upload"),
        });
    }
    frames.push(RawFrame {
        index: frames.len(),
        received,
        bytes,
        byte_offset,
    });
    Ok(())
}

/// Splits an upload into frames.
///
/// - [`FrameFormat::Ax25Hex`]: text, one frame per line as hex (spaces or tabs allowed between
///   bytes, not inside one; case-insensitive); an optional leading RFC 3339 timestamp followed
///   by whitespace and/or `'|'` before the hex; blank lines and lines whose first non-blank
///   character is `'#'` are ignored; `\r\n` line ends are accepted. A bad hex character or an
///   odd digit count is an error naming the line and column (1-based, in bytes).
/// - [`FrameFormat::Kiss`]: a KISS byte stream (FEND=0xC0, FESC=0xDB, TFEND=0xDC,
///   TFESC=0xDD). Every FEND ends a frame; each frame starts with a command byte, and only
///   `0x00` (data frame, port 0) is kept, other commands are skipped. A FESC followed by
///   anything but TFEND/TFESC is an error at the FESC's byte offset; bytes after the last FEND
///   are an error ("truncated KISS frame at byte N"); empty frames between consecutive FENDs
///   are ignored.
/// - [`FrameFormat::Satnogs`]: a SatNOGS DB JSON export if the first non-whitespace byte is
///   `'['` (an array of objects with `"frame"`, a hex string, and optionally `"timestamp"`,
///   RFC 3339 or null), otherwise one raw binary `data_*` file whose bytes are one AX.25 frame
///   (spec §1). A valid AX.25 frame never starts with `'['` or whitespace, as those bytes have
///   bit 0 set or shift to control characters. Bad JSON or a missing or bad `"frame"` is an
///   error naming the array index.
///
/// At least one frame is required, at most [`MAX_FRAMES`].
pub fn split_frames(format: FrameFormat, body: &[u8]) -> Result<Vec<RawFrame>, UploadError> {
    let frames = match format {
        FrameFormat::Ax25Hex => split_hex_lines(body)?,
        FrameFormat::Kiss => split_kiss(body)?,
        FrameFormat::Satnogs => split_satnogs(body)?,
    };
    if frames.is_empty() {
        return Err(UploadError {
            line: None,
            byte: None,
            frame: None,
            reason: format!("upload holds no frames ({})", format.as_str()),
        });
    }
    Ok(frames)
}

// ---------------------------------------------------------------------------------------------
// ax25-hex
// ---------------------------------------------------------------------------------------------

/// Space or tab: the separators allowed between hex bytes.
fn is_blank(b: u8) -> bool {
    b == b' ' || b == b'\t'
}

/// A byte for an error message: `'x'` if printable ASCII, else `0xNN`.
pub(crate) fn show_byte(b: u8) -> String {
    if b.is_ascii_graphic() {
        format!("'{}'", b as char)
    } else {
        format!("0x{b:02x}")
    }
}

/// A hex parse failure at index `at` of the parsed text.
pub(crate) struct HexError {
    pub(crate) at: usize,
    pub(crate) reason: String,
}

/// Parses hex digits (either case) with optional spaces or tabs between bytes.
pub(crate) fn parse_hex(text: &[u8]) -> Result<Vec<u8>, HexError> {
    let mut out = Vec::with_capacity(text.len() / 2);
    // The high nibble seen so far and where it was.
    let mut pending: Option<(usize, u8)> = None;
    let odd = |at: usize| HexError {
        at,
        reason: "odd number of hex digits: this digit has no partner".to_string(),
    };
    for (i, &c) in text.iter().enumerate() {
        if is_blank(c) {
            if let Some((at, _)) = pending {
                return Err(odd(at));
            }
            continue;
        }
        let Some(nibble) = hex_value(c) else {
            return Err(HexError {
                at: i,
                reason: format!("bad hex character {}", show_byte(c)),
            });
        };
        match pending.take() {
            Some((_, high)) => out.push((high << 4) | nibble),
            None => pending = Some((i, nibble)),
        }
    }
    match pending {
        Some((at, _)) => Err(odd(at)),
        None => Ok(out),
    }
}

/// The value of one hex digit.
fn hex_value(c: u8) -> Option<u8> {
    match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    }
}

/// Parses an RFC 3339 timestamp into UTC.
fn parse_rfc3339(text: &str) -> Option<DateTime<Utc>> {
    DateTime::parse_from_rfc3339(text)
        .ok()
        .map(|t| t.with_timezone(&Utc))
}

/// A line's reception time and the index in the line where its hex starts.
type LinePrefix = (Option<DateTime<Utc>>, usize);

/// Length of the token at the start of `text`: up to a blank or `'|'`.
fn token_len(text: &[u8]) -> usize {
    text.iter()
        .position(|&b| is_blank(b) || b == b'|')
        .unwrap_or(text.len())
}

/// The optional leading timestamp of an ax25-hex line whose first non-blank byte is at
/// `first`: RFC 3339 (`2018-08-22T13:48:22Z`; a single space may replace the `T`). Returns
/// the timestamp and where the hex starts, or an error position in the line and a reason.
fn line_prefix(line: &[u8], first: usize) -> Result<LinePrefix, (usize, String)> {
    let rest = line.get(first..).unwrap_or_default();
    let mut len = token_len(rest);
    let token = rest.get(..len).unwrap_or_default();
    if token.is_empty() || token.iter().all(u8::is_ascii_hexdigit) {
        return Ok((None, first));
    }
    let text = |bytes: &[u8]| std::str::from_utf8(bytes).ok().map(str::to_owned);
    let mut parsed = text(token).as_deref().and_then(parse_rfc3339);
    if parsed.is_none() && rest.get(len) == Some(&b' ') {
        // "date time": join the two tokens with 'T'.
        let time = rest.get(len + 1..).unwrap_or_default();
        let time = time.get(..token_len(time)).unwrap_or_default();
        if let (Some(date), Some(time)) = (text(token), text(time)) {
            parsed = parse_rfc3339(&format!("{date}T{time}"));
            if parsed.is_some() {
                len += 1 + time.len();
            }
        }
    }
    let Some(received) = parsed else {
        let looks_like_time = token.first().is_some_and(u8::is_ascii_digit)
            && token.iter().any(|&b| b == b'-' || b == b':');
        if looks_like_time {
            return Err((
                first,
                format!(
                    "bad RFC 3339 timestamp '{}'",
                    String::from_utf8_lossy(token)
                ),
            ));
        }
        // Not a timestamp: let the hex parser name the first bad character.
        return Ok((None, first));
    };
    let skip_blanks = |mut at: usize| {
        while line.get(at).is_some_and(|&b| is_blank(b)) {
            at += 1;
        }
        at
    };
    let mut at = skip_blanks(first + len);
    if line.get(at) == Some(&b'|') {
        at = skip_blanks(at + 1);
    }
    Ok((Some(received), at))
}

/// Splits an ax25-hex upload (see [`split_frames`]).
fn split_hex_lines(body: &[u8]) -> Result<Vec<RawFrame>, UploadError> {
    let mut frames = Vec::new();
    // A UTF-8 byte-order mark is not content.
    let start = if body.starts_with(&[0xEF, 0xBB, 0xBF]) {
        3
    } else {
        0
    };
    let text = body.get(start..).unwrap_or_default();
    let mut line_start = start;
    for (line_index, raw_line) in text.split(|&b| b == b'\n').enumerate() {
        let line_no = line_index + 1;
        let this_start = line_start;
        line_start += raw_line.len() + 1;
        let line = raw_line.strip_suffix(b"\r").unwrap_or(raw_line);
        let Some(first) = line.iter().position(|&b| !is_blank(b)) else {
            continue; // blank line
        };
        if line.get(first) == Some(&b'#') {
            continue; // comment
        }
        let error = |at: usize, reason: String| UploadError {
            line: Some(line_no),
            byte: Some(this_start + at),
            frame: Some(frames.len()),
            reason: format!("{reason} at column {}", at + 1),
        };
        let (received, hex_start) = line_prefix(line, first).map_err(|(at, r)| error(at, r))?;
        let hex = line.get(hex_start..).unwrap_or_default();
        let bytes = parse_hex(hex).map_err(|e| error(hex_start + e.at, e.reason))?;
        if bytes.is_empty() {
            return Err(error(
                hex_start,
                "no hex frame after the timestamp".to_string(),
            ));
        }
        push_frame(&mut frames, received, bytes, this_start + hex_start).map_err(|e| {
            UploadError {
                line: Some(line_no),
                ..e
            }
        })?;
    }
    Ok(frames)
}

// ---------------------------------------------------------------------------------------------
// KISS
// ---------------------------------------------------------------------------------------------

/// Splits a KISS stream (see [`split_frames`]).
fn split_kiss(body: &[u8]) -> Result<Vec<RawFrame>, UploadError> {
    let mut frames = Vec::new();
    let mut start = 0;
    for (i, &b) in body.iter().enumerate() {
        if b != FEND {
            continue;
        }
        let chunk = body.get(start..i).unwrap_or_default();
        if !chunk.is_empty() {
            kiss_chunk(chunk, start, &mut frames)?;
        }
        start = i + 1;
    }
    if start < body.len() {
        return Err(UploadError {
            line: None,
            byte: Some(start),
            frame: Some(frames.len()),
            reason: format!("truncated KISS frame at byte {start} (no closing FEND)"),
        });
    }
    Ok(frames)
}

/// Unescapes the bytes between two FENDs (starting at body offset `start`) and keeps the
/// frame if its command byte is a port-0 data frame.
fn kiss_chunk(chunk: &[u8], start: usize, frames: &mut Vec<RawFrame>) -> Result<(), UploadError> {
    let out = super::kiss::unescape(chunk).map_err(|e| {
        let at = start + e.at;
        let after = e
            .next
            .map_or_else(|| "FEND".to_string(), |b| format!("0x{b:02x}"));
        UploadError {
            line: None,
            byte: Some(at),
            frame: Some(frames.len()),
            reason: format!(
                "FESC at byte {at} followed by {after}, not TFEND (0xdc) or TFESC (0xdd)"
            ),
        }
    })?;
    match out.split_first() {
        Some((&KISS_DATA_PORT0, data)) => push_frame(frames, None, data.to_vec(), start + 1),
        _ => Ok(()), // another command or port: not a frame for us
    }
}

// ---------------------------------------------------------------------------------------------
// SatNOGS
// ---------------------------------------------------------------------------------------------

/// Splits a SatNOGS upload (see [`split_frames`]).
fn split_satnogs(body: &[u8]) -> Result<Vec<RawFrame>, UploadError> {
    let first = body.iter().position(|b| !b.is_ascii_whitespace());
    match first {
        Some(open) if body.get(open) == Some(&b'[') => split_satnogs_json(body, open),
        _ if body.is_empty() => Ok(Vec::new()),
        _ => {
            let mut frames = Vec::new();
            push_frame(&mut frames, None, body.to_vec(), 0)?;
            Ok(frames)
        }
    }
}

/// 1-based line of byte `at` in `body`.
fn line_of(body: &[u8], at: usize) -> usize {
    let end = at.min(body.len());
    body.get(..end)
        .unwrap_or_default()
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// Offset in `text` of serde_json's 1-based (line, column) error position.
fn offset_of(text: &[u8], line: usize, column: usize) -> usize {
    let mut line_start = 0;
    let mut current = 1;
    for (i, &b) in text.iter().enumerate() {
        if current >= line {
            break;
        }
        if b == b'\n' {
            current += 1;
            line_start = i + 1;
        }
    }
    line_start
        .saturating_add(column.saturating_sub(1))
        .min(text.len())
}

/// First non-whitespace index at or after `at`.
fn skip_ws(body: &[u8], mut at: usize) -> usize {
    while body.get(at).is_some_and(u8::is_ascii_whitespace) {
        at += 1;
    }
    at
}

/// Parses a SatNOGS DB JSON export whose `'['` is at `open`, one element at a time so that
/// errors name the array index and byte.
fn split_satnogs_json(body: &[u8], open: usize) -> Result<Vec<RawFrame>, UploadError> {
    let mut frames = Vec::new();
    let error = |at: usize, index: Option<usize>, reason: String| UploadError {
        line: Some(line_of(body, at)),
        byte: Some(at),
        frame: index,
        reason,
    };
    let mut at = skip_ws(body, open + 1);
    if body.get(at) == Some(&b']') {
        at += 1;
    } else {
        let mut index = 0;
        loop {
            let rest = body.get(at..).unwrap_or_default();
            let mut stream = serde_json::Deserializer::from_slice(rest).into_iter::<Value>();
            let element = match stream.next() {
                Some(Ok(value)) => value,
                Some(Err(e)) => {
                    let message = e.to_string();
                    let message = message
                        .rsplit_once(" at line ")
                        .map_or(message.as_str(), |(m, _)| m);
                    let pos = at + offset_of(rest, e.line(), e.column());
                    return Err(error(
                        pos,
                        Some(index),
                        format!("JSON element {index}: bad JSON: {message}"),
                    ));
                }
                None => {
                    return Err(error(
                        body.len(),
                        Some(index),
                        "unterminated JSON array".to_string(),
                    ))
                }
            };
            let element_start = skip_ws(body, at);
            let end = at + stream.byte_offset();
            let (bytes, received) = satnogs_element(&element, index)
                .map_err(|reason| error(element_start, Some(index), reason))?;
            push_frame(&mut frames, received, bytes, element_start).map_err(|e| UploadError {
                line: Some(line_of(body, element_start)),
                ..e
            })?;
            index += 1;
            at = skip_ws(body, end);
            match body.get(at) {
                Some(b',') => at += 1,
                Some(b']') => {
                    at += 1;
                    break;
                }
                Some(&other) => {
                    return Err(error(
                        at,
                        Some(index),
                        format!(
                            "expected ',' or ']' after JSON element {}, found {}",
                            index - 1,
                            show_byte(other)
                        ),
                    ))
                }
                None => {
                    return Err(error(
                        at,
                        Some(index),
                        "unterminated JSON array".to_string(),
                    ))
                }
            }
        }
    }
    let trailing = skip_ws(body, at);
    if trailing < body.len() {
        return Err(error(
            trailing,
            None,
            "unexpected data after the JSON array".to_string(),
        ));
    }
    Ok(frames)
}

/// The frame bytes and reception time of one SatNOGS DB export element.
fn satnogs_element(
    element: &Value,
    index: usize,
) -> Result<(Vec<u8>, Option<DateTime<Utc>>), String> {
    let Some(object) = element.as_object() else {
        return Err(format!("JSON element {index} is not an object"));
    };
    let hex = match object.get("frame") {
        Some(Value::String(hex)) => hex,
        Some(_) => return Err(format!("JSON element {index}: \"frame\" is not a string")),
        None => return Err(format!("JSON element {index}: missing \"frame\"")),
    };
    let bytes = parse_hex(hex.as_bytes()).map_err(|e| {
        format!(
            "JSON element {index}: \"frame\": {} at character {}",
            e.reason,
            e.at + 1
        )
    })?;
    if bytes.is_empty() {
        return Err(format!("JSON element {index}: \"frame\" is empty"));
    }
    let received = match object.get("timestamp") {
        None | Some(Value::Null) => None,
        Some(Value::String(text)) => Some(parse_rfc3339(text).ok_or_else(|| {
            format!("JSON element {index}: \"timestamp\" {text:?} is not RFC 3339")
        })?),
        Some(_) => {
            return Err(format!(
                "JSON element {index}: \"timestamp\" is not a string"
            ))
        }
    };
    Ok((bytes, received))
}

// ---------------------------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------------------------
