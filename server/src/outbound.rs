//! The one rule for every connection MagOps opens to the outside (webhooks and the TLE feed
//! share one [`Outbound`]): no loopback, private, link-local, CGNAT, multicast or
//! other internal address, checked after DNS resolution (a resolver that drops such addresses,
//! so that a name resolving, or rebinding, to one is never reached) and on literal-IP hosts
//! (which skip the resolver); no redirects; no proxy taken from the environment (a proxy would
//! resolve the name itself). `--allow-private-targets` lifts the address rule, for a receiver
//! on site and the tests; never the rest. https is rustls with the Mozilla roots compiled in
//! (webpki-roots: the same roots on every host, no system store to find).
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

/// What MagOps calls itself to the servers it reaches.
pub const USER_AGENT: &str = concat!("magops/", env!("CARGO_PKG_VERSION"));
/// How long opening a connection may take.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(5);

/// Why `ip` may not be reached from MagOps, or `None` when it may (a public address).
pub fn forbidden(ip: IpAddr) -> Option<&'static str> {
    match ip {
        IpAddr::V4(v4) => forbidden_v4(v4),
        IpAddr::V6(v6) => match v6.to_ipv4_mapped() {
            Some(v4) => forbidden_v4(v4),
            None => forbidden_v6(v6),
        },
    }
}

fn forbidden_v4(ip: Ipv4Addr) -> Option<&'static str> {
    let o = ip.octets();
    Some(match o {
        [0, ..] => "unspecified (0.0.0.0/8)",
        [127, ..] => "loopback (127.0.0.0/8)",
        [10, ..] => "private (10.0.0.0/8)",
        [172, b, ..] if (16..32).contains(&b) => "private (172.16.0.0/12)",
        [192, 168, ..] => "private (192.168.0.0/16)",
        [169, 254, ..] => "link-local (169.254.0.0/16, where cloud metadata answers)",
        [100, b, ..] if (64..128).contains(&b) => "shared address space (CGNAT, 100.64.0.0/10)",
        [192, 0, 0, _] => "IETF protocol assignments (192.0.0.0/24)",
        [192, 0, 2, _] | [198, 51, 100, _] | [203, 0, 113, _] => "documentation",
        [198, 18 | 19, ..] => "benchmarking (198.18.0.0/15)",
        [224..=239, ..] => "multicast (224.0.0.0/4)",
        [240..=255, ..] => "reserved or broadcast (240.0.0.0/4)",
        _ => return None,
    })
}

fn forbidden_v6(ip: Ipv6Addr) -> Option<&'static str> {
    let s = ip.segments();
    // Addresses that carry an IPv4 address are judged by it: IPv4-compatible (::a.b.c.d),
    // NAT64 (64:ff9b::/96) and 6to4 (2002::/16).
    let embedded = |hi: u16, lo: u16| {
        forbidden_v4(Ipv4Addr::new(
            (hi >> 8) as u8,
            hi as u8,
            (lo >> 8) as u8,
            lo as u8,
        ))
    };
    if ip.is_unspecified() {
        Some("unspecified (::)")
    } else if ip.is_loopback() {
        Some("loopback (::1)")
    } else if s[0] & 0xfe00 == 0xfc00 {
        Some("unique local (fc00::/7)")
    } else if s[0] & 0xffc0 == 0xfe80 {
        Some("link-local (fe80::/10)")
    } else if s[0] & 0xffc0 == 0xfec0 {
        Some("site-local (fec0::/10)")
    } else if s[0] & 0xff00 == 0xff00 {
        Some("multicast (ff00::/8)")
    } else if s[..6] == [0; 6] {
        embedded(s[6], s[7]).or(Some("IPv4-compatible (::/96)"))
    } else if s[..6] == [0x64, 0xff9b, 0, 0, 0, 0] {
        embedded(s[6], s[7])
    } else if s[0] == 0x2002 {
        embedded(s[1], s[2])
    } else if s[0] == 0x2001 && s[1] == 0 {
        Some("Teredo (2001::/32)")
    } else if s[0] == 0x2001 && s[1] == 0xdb8 {
        Some("documentation (2001:db8::/32)")
    } else if s[..4] == [0x100, 0, 0, 0] {
        Some("discard (100::/64)")
    } else {
        None
    }
}

/// The resolver of an [`Outbound`] client: the system's, keeping only the addresses
/// [`forbidden`] lets through; a name with none fails to resolve.
struct PublicOnly;

impl reqwest::dns::Resolve for PublicOnly {
    fn resolve(&self, name: reqwest::dns::Name) -> reqwest::dns::Resolving {
        let host = name.as_str().to_string();
        Box::pin(async move {
            let all: Vec<SocketAddr> = tokio::net::lookup_host((host.as_str(), 0)).await?.collect();
            let public: Vec<SocketAddr> = all
                .iter()
                .copied()
                .filter(|a| forbidden(a.ip()).is_none())
                .collect();
            if public.is_empty() {
                let why = all
                    .first()
                    .and_then(|a| forbidden(a.ip()).map(|w| format!("{} is {w}", a.ip())))
                    .unwrap_or_else(|| "no address".into());
                return Err(
                    format!("{host} resolves to no address MagOps may reach ({why})").into(),
                );
            }
            let addrs: reqwest::dns::Addrs = Box::new(public.into_iter());
            Ok(addrs)
        })
    }
}

/// An HTTP client under the outbound rule, and the check of a URL's literal address.
#[derive(Clone)]
pub struct Outbound {
    client: reqwest::Client,
    allow_private: bool,
}

impl Outbound {
    /// A client that follows no redirect, uses no proxy and, unless `allow_private`, reaches
    /// public addresses only.
    pub fn new(allow_private: bool) -> Self {
        let builder = reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .referer(false)
            .no_proxy()
            .user_agent(USER_AGENT)
            .connect_timeout(CONNECT_TIMEOUT);
        let builder = if allow_private {
            builder
        } else {
            builder.dns_resolver(Arc::new(PublicOnly))
        };
        // Building fails only when the TLS backend cannot start: rustls with compiled-in
        // roots needs nothing from the host.
        let client = builder.build().expect("an HTTP client with rustls");
        Self {
            client,
            allow_private,
        }
    }

    /// The client, for requests to URLs [`Outbound::check`] passed.
    pub fn client(&self) -> &reqwest::Client {
        &self.client
    }

    /// Whether this may reach internal addresses (`--allow-private-targets`).
    pub fn allows_private(&self) -> bool {
        self.allow_private
    }

    /// The URL parsed, when it is http(s) with a host, and its host is not a literal address
    /// the rule forbids (a literal address never reaches the resolver). Names are checked
    /// when they resolve, at every connection.
    pub fn check(&self, url: &str) -> Result<reqwest::Url, String> {
        let parsed = reqwest::Url::parse(url).map_err(|e| format!("`{url}` is not a URL: {e}"))?;
        if !matches!(parsed.scheme(), "http" | "https") {
            return Err(format!("`{url}` is not an http:// or https:// URL"));
        }
        let Some(host) = parsed.host_str().filter(|h| !h.is_empty()) else {
            return Err(format!("`{url}` has no host"));
        };
        // The parser writes every spelling of an address (2130706433, 0x7f.1) in its
        // canonical form, IPv6 in brackets; a name never parses as an address.
        let ip = host
            .trim_start_matches('[')
            .trim_end_matches(']')
            .parse::<IpAddr>()
            .ok();
        if let Some(ip) = ip.filter(|_| !self.allow_private) {
            if let Some(why) = forbidden(ip) {
                return Err(refusal(&ip.to_string(), why));
            }
        }
        Ok(parsed)
    }

    /// [`Outbound::check`], and for a name, that it resolves now to some address the rule
    /// lets through (a name that does not resolve now is let through: it is checked again at
    /// every connection).
    pub async fn check_now(&self, url: &str) -> Result<reqwest::Url, String> {
        let parsed = self.check(url)?;
        if self.allow_private {
            return Ok(parsed);
        }
        let name = parsed.host_str().unwrap_or_default();
        if !name.starts_with('[') && name.parse::<IpAddr>().is_err() {
            if let Ok(addrs) = tokio::net::lookup_host((name, 0)).await {
                let addrs: Vec<SocketAddr> = addrs.collect();
                if let Some(a) = addrs.first() {
                    if addrs.iter().all(|a| forbidden(a.ip()).is_some()) {
                        let why = forbidden(a.ip()).unwrap_or_default();
                        return Err(refusal(
                            &format!("{name} resolves to {}, which", a.ip()),
                            why,
                        ));
                    }
                }
            }
        }
        Ok(parsed)
    }
}

/// A `GET` of a URL [`Outbound::check`] passed, its body read up to `max_bytes` (more is an
/// error, not a truncation) within `timeout`: the status and the body. The error is in words
/// that name no more than the failure's kind (a connection, a timeout, a size), so that what
/// is kept of it tells nothing of the network behind.
pub async fn get_capped(
    outbound: &Outbound,
    url: &str,
    max_bytes: usize,
    timeout: Duration,
) -> Result<(u16, Vec<u8>), String> {
    let checked = outbound.check(url)?;
    let fetch = async {
        let mut answer = outbound
            .client()
            .get(checked)
            .header(reqwest::header::ACCEPT, "application/json")
            .send()
            .await
            .map_err(|e| failure_words(&e))?;
        let status = answer.status().as_u16();
        if answer
            .content_length()
            .is_some_and(|n| n > max_bytes as u64)
        {
            return Err(format!("the answer is larger than {max_bytes} bytes"));
        }
        let mut body = Vec::new();
        while let Some(chunk) = answer.chunk().await.map_err(|e| failure_words(&e))? {
            if body.len() + chunk.len() > max_bytes {
                return Err(format!("the answer is larger than {max_bytes} bytes"));
            }
            body.extend_from_slice(&chunk);
        }
        Ok((status, body))
    };
    tokio::time::timeout(timeout, fetch)
        .await
        .unwrap_or_else(|_| Err(format!("no answer within {} s", timeout.as_secs())))
}

/// A client error as its kind only.
fn failure_words(e: &reqwest::Error) -> String {
    if e.is_timeout() {
        "the request timed out".into()
    } else if e.is_connect() {
        "the connection failed".into()
    } else if e.is_body() || e.is_decode() {
        "the answer broke off".into()
    } else {
        "the request failed".into()
    }
}

fn refusal(what: &str, why: &str) -> String {
    format!(
        "{what} is {why}: MagOps reaches only public addresses (MAGOPS_ALLOW_PRIVATE_TARGETS lets a receiver on site be reached)"
    )
}

/// The scheme and host of a URL, without its user, password, port, path or query (which may
/// carry a receiver's secret): what the audit keeps.
pub fn redacted(url: &str) -> String {
    match reqwest::Url::parse(url) {
        Ok(u) => match u.host_str() {
            Some(host) => format!("{}://{host}", u.scheme()),
            None => format!("{}:", u.scheme()),
        },
        Err(_) => "(not a URL)".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn internal_addresses_are_forbidden_and_public_ones_not() {
        for bad in [
            "0.0.0.0",
            "127.0.0.1",
            "127.8.9.10",
            "10.1.2.3",
            "172.16.0.1",
            "172.31.255.255",
            "192.168.1.1",
            "169.254.169.254",
            "100.64.0.1",
            "100.127.255.255",
            "224.0.0.1",
            "255.255.255.255",
            "::",
            "::1",
            "fc00::1",
            "fd12:3456::1",
            "fe80::1",
            "ff02::1",
            "::ffff:127.0.0.1",
            "::ffff:169.254.169.254",
            "::127.0.0.1",
            "64:ff9b::a9fe:a9fe",
            "2002:7f00:1::",
        ] {
            let ip: IpAddr = bad.parse().unwrap();
            assert!(forbidden(ip).is_some(), "{bad} let through");
        }
        for good in [
            "1.1.1.1",
            "8.8.8.8",
            "172.32.0.1",
            "100.128.0.1",
            "193.0.14.129",
            "2606:4700::1111",
            "2a00:1450:4001::200e",
            "::ffff:8.8.8.8",
        ] {
            let ip: IpAddr = good.parse().unwrap();
            assert_eq!(forbidden(ip), None, "{good} forbidden");
        }
    }

    #[test]
    fn literal_addresses_in_any_spelling_are_refused_unless_allowed() {
        let strict = Outbound::new(false);
        // Each spelling is refused as the address it is, named in its canonical form.
        for (bad, why) in [
            ("http://127.0.0.1:8080/hook", "127.0.0.1 is loopback"),
            ("http://2130706433/", "127.0.0.1 is loopback"),
            ("http://0x7f.1/", "127.0.0.1 is loopback"),
            ("http://[::1]/", "::1 is loopback (::1)"),
            ("http://[::ffff:7f00:1]/", "is loopback (127.0.0.0/8)"),
            (
                "http://169.254.169.254/latest/meta-data/",
                "169.254.169.254 is link-local",
            ),
            ("https://10.0.0.1/", "10.0.0.1 is private (10.0.0.0/8)"),
            ("http://0/", "0.0.0.0 is unspecified"),
        ] {
            let error = strict.check(bad).expect_err(bad);
            assert!(
                error.contains(why) && error.contains("MagOps reaches only public addresses"),
                "{bad}: {error}"
            );
        }
        assert!(strict.check("https://hooks.example.org/x?y=1").is_ok());
        assert_eq!(
            strict.check("ftp://example.org/").unwrap_err(),
            "`ftp://example.org/` is not an http:// or https:// URL"
        );
        assert!(Outbound::new(true).check("http://127.0.0.1:9/x").is_ok());
    }

    /// https works (issue 25): without a TLS backend reqwest refuses an https URL before it
    /// connects (a builder error, "scheme is not http"), so every https webhook failed. With
    /// rustls the request goes as far as the connection: to a closed port that is a connect
    /// error. Fails on the old build (no TLS feature), where the error is not `is_connect`.
    #[tokio::test]
    async fn https_urls_get_as_far_as_connecting() {
        let closed = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let port = closed.local_addr().unwrap().port();
        drop(closed);
        let out = Outbound::new(true);
        let err = out
            .client()
            .get(format!("https://127.0.0.1:{port}/hook"))
            .send()
            .await
            .unwrap_err();
        assert!(err.is_connect(), "{err:?}");
        assert!(!err.is_builder(), "{err:?}");
        let words = get_capped(
            &out,
            &format!("https://127.0.0.1:{port}/gp.php"),
            1024,
            Duration::from_secs(5),
        )
        .await
        .unwrap_err();
        assert_eq!(words, "the connection failed");
    }

    #[test]
    fn the_audit_keeps_only_scheme_and_host() {
        assert_eq!(
            redacted("http://user:s3cr3t@127.0.0.1:18940/hook?key=SECRETKEY123#f"),
            "http://127.0.0.1"
        );
        assert_eq!(
            redacted("https://hooks.slack.com/services/T0/B0/XYZ"),
            "https://hooks.slack.com"
        );
    }
}
