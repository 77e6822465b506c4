//! A KISS TNC over TCP (`--tnc kiss+tcp://HOST:PORT`): Direwolf's KISS port (8001 by default),
//! or any TNC or soundmodem that takes KISS frames on a TCP port. One connection per
//! transmission, bounded in time: connect, write the KISS frame, close. A TNC sends nothing back
//! for a data frame, so what it "accepted" is what its TCP connection took.
use std::fmt;
use std::time::Duration;
use tokio::io::AsyncWriteExt;

/// The URL scheme of a KISS TNC over TCP.
pub const SCHEME: &str = "kiss+tcp";
/// The port when the URL names none: Direwolf's KISS-over-TCP port.
pub const DEFAULT_PORT: u16 = 8001;
/// Longest wait for the TNC to accept the connection (name lookup included).
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);
/// Longest wait for the TNC to take the frame's bytes.
pub const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

/// Where the TNC listens: a host (name, IPv4, or IPv6 without brackets) and a port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TncAddr {
    pub host: String,
    pub port: u16,
}

impl TncAddr {
    /// Parses `kiss+tcp://HOST[:PORT][/]` (HOST a name, an IPv4 address or `[IPv6]`; PORT
    /// 1–65535, [`DEFAULT_PORT`] when absent), saying what is wrong with anything else.
    pub fn parse(text: &str) -> Result<Self, String> {
        let text = text.trim();
        let want =
            format!("a TNC is `{SCHEME}://HOST:PORT` (Direwolf's KISS port is {DEFAULT_PORT})");
        let rest = text
            .split_once("://")
            .filter(|(scheme, _)| scheme.eq_ignore_ascii_case(SCHEME))
            .map(|(_, rest)| rest)
            .ok_or_else(|| format!("`{text}`: {want}"))?;
        let authority = rest.strip_suffix('/').unwrap_or(rest);
        if authority.contains(['/', '?', '#', '@']) {
            return Err(format!(
                "`{text}`: no user, path, query or fragment; {want}"
            ));
        }
        let (host, port) =
            match authority.strip_prefix('[') {
                Some(v6) => {
                    let (host, after) = v6
                        .split_once(']')
                        .ok_or_else(|| format!("`{text}`: an IPv6 address ends with `]`"))?;
                    host.parse::<std::net::Ipv6Addr>()
                        .map_err(|_| format!("`{text}`: `{host}` is not an IPv6 address"))?;
                    match after {
                        "" => (host, None),
                        p => (
                            host,
                            Some(p.strip_prefix(':').ok_or_else(|| {
                                format!("`{text}`: a port follows `]` after a `:`")
                            })?),
                        ),
                    }
                }
                None => match authority.split_once(':') {
                    Some((h, p)) => (h, Some(p)),
                    None => (authority, None),
                },
            };
        let v6 = authority.starts_with('[');
        let name_ok = !host.is_empty()
            && host.len() <= 253
            && host
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'.');
        if !v6 && !name_ok {
            return Err(format!(
                "`{text}`: `{host}` is not a host name or address; {want}"
            ));
        }
        let port = match port {
            None => DEFAULT_PORT,
            Some(p) => p
                .parse::<u16>()
                .ok()
                .filter(|&p| p > 0)
                .ok_or_else(|| format!("`{text}`: the port `{p}` is not 1–65535"))?,
        };
        Ok(Self {
            host: host.to_ascii_lowercase(),
            port,
        })
    }
}

impl fmt::Display for TncAddr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.host.contains(':') {
            write!(f, "{SCHEME}://[{}]:{}", self.host, self.port)
        } else {
            write!(f, "{SCHEME}://{}:{}", self.host, self.port)
        }
    }
}

impl std::str::FromStr for TncAddr {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::parse(s)
    }
}

/// Why a transmission did not reach the TNC, with the bytes it took before.
#[derive(Debug, thiserror::Error)]
pub enum TncError {
    #[error("no connection within {0:?}")]
    ConnectTimeout(Duration),
    #[error("the connection failed: {0}")]
    Connect(std::io::Error),
    #[error("{written} of {total} bytes written within {timeout:?}")]
    WriteTimeout {
        written: usize,
        total: usize,
        timeout: Duration,
    },
    #[error("{written} of {total} bytes written, then: {error}")]
    Write {
        written: usize,
        total: usize,
        error: std::io::Error,
    },
}

/// Sends `bytes` (one or more KISS frames) to the TNC at `addr` on a connection of its own;
/// the bytes it accepted (all of them, or an error saying how many).
pub async fn send(addr: &TncAddr, bytes: &[u8]) -> Result<usize, TncError> {
    send_within(addr, bytes, CONNECT_TIMEOUT, WRITE_TIMEOUT).await
}

/// [`send`] with the given timeouts.
pub async fn send_within(
    addr: &TncAddr,
    bytes: &[u8],
    connect_timeout: Duration,
    write_timeout: Duration,
) -> Result<usize, TncError> {
    let mut stream = tokio::time::timeout(
        connect_timeout,
        tokio::net::TcpStream::connect((addr.host.as_str(), addr.port)),
    )
    .await
    .map_err(|_| TncError::ConnectTimeout(connect_timeout))?
    .map_err(TncError::Connect)?;
    // Each frame as soon as it is written: a TNC keys up per frame.
    let _ = stream.set_nodelay(true);
    let mut written = 0;
    let total = bytes.len();
    let writing = async {
        while written < total {
            match stream.write(&bytes[written..]).await {
                Ok(0) => {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::WriteZero,
                        "the TNC closed the connection",
                    ))
                }
                Ok(n) => written += n,
                Err(e) => return Err(e),
            }
        }
        stream.flush().await?;
        // A FIN after the frame: the TNC sees the end of the stream, not a reset.
        stream.shutdown().await
    };
    let outcome = tokio::time::timeout(write_timeout, writing).await;
    match outcome {
        Ok(Ok(())) => Ok(total),
        Ok(Err(error)) => Err(TncError::Write {
            written,
            total,
            error,
        }),
        Err(_) => Err(TncError::WriteTimeout {
            written,
            total,
            timeout: write_timeout,
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_parse_or_say_why_not() {
        let ok = |t: &str| TncAddr::parse(t).unwrap().to_string();
        assert_eq!(ok("kiss+tcp://localhost:8001"), "kiss+tcp://localhost:8001");
        assert_eq!(
            ok("KISS+TCP://Direwolf.local"),
            "kiss+tcp://direwolf.local:8001"
        );
        assert_eq!(
            ok("kiss+tcp://127.0.0.1:8100/"),
            "kiss+tcp://127.0.0.1:8100"
        );
        assert_eq!(ok("kiss+tcp://[::1]:8001"), "kiss+tcp://[::1]:8001");
        for (bad, says) in [
            ("tcp://localhost:8001", "kiss+tcp://HOST:PORT"),
            ("localhost:8001", "kiss+tcp://HOST:PORT"),
            ("kiss+tcp://:8001", "not a host"),
            ("kiss+tcp://host:0", "not 1–65535"),
            ("kiss+tcp://host:99999", "not 1–65535"),
            ("kiss+tcp://host:80/kiss", "no user, path"),
            ("kiss+tcp://u@host:80", "no user, path"),
            ("kiss+tcp://[::1", "ends with `]`"),
            ("kiss+tcp://[nope]:1", "not an IPv6"),
            ("kiss+tcp://ho st:1", "not a host"),
        ] {
            let e = TncAddr::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }

    #[tokio::test]
    async fn a_closed_port_is_an_error_not_a_hang() {
        // A port just freed: nothing listens on it.
        let port = {
            let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
            l.local_addr().unwrap().port()
        };
        let addr = TncAddr::parse(&format!("kiss+tcp://127.0.0.1:{port}")).unwrap();
        let e = send(&addr, &[0xC0, 0x00, 0xC0]).await.unwrap_err();
        assert!(matches!(e, TncError::Connect(_)), "{e}");
    }
}
