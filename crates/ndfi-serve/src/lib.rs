//! `ndfi serve`: the live NDF in a browser (docs/design.md §9).
//!
//! A small HTTP server on std's sockets. It answers the page and its module
//! (both in the binary) and upgrades `/ws` to a WebSocket, one thread a
//! connection. Each socket drives its own [`Session`] over the one shared
//! [`Library`], so tabs have cameras of their own and share the data.
//!
//! Security is Jupyter's: it binds 127.0.0.1 unless told otherwise; every
//! request carries the token (query, cookie or `Authorization: token …`)
//! or gets 403; a socket's `Origin`, when sent, must be the page's own
//! host; messages are bounded in size and checked, a bad one is dropped
//! and logged; no request names a file.

#![forbid(unsafe_code)]

mod client;
pub mod http;

use std::io::Write;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

pub use client::{Limits, WINDOW};
use ndfi::live::session::{Library, PAGE_HTML, VIEW_JS};

use http::{read_head, refuse, respond, HeadError, Request};

/// How the server listens and whom it lets in.
#[derive(Clone, Debug)]
pub struct Config {
    /// Address to bind: `127.0.0.1` unless `--host` says otherwise.
    pub host: String,
    /// Port; 0 takes a free one (printed).
    pub port: u16,
    /// The token every request needs; a random one when `None`.
    pub token: Option<String>,
    pub limits: Limits,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            host: "127.0.0.1".into(),
            port: 8750,
            token: None,
            limits: Limits::default(),
        }
    }
}

/// Why the server could not start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        addr: String,
        source: std::io::Error,
    },
    #[error("cannot make a token: {0}")]
    Token(String),
    #[error("--token must be 8 to 128 letters, digits, '-' or '_'")]
    BadToken,
}

/// A bound server, not yet answering.
pub struct Server {
    listener: TcpListener,
    token: Arc<str>,
    lib: Arc<Library>,
    limits: Limits,
}

/// A new random token: 24 bytes as hex.
pub fn random_token() -> Result<String, ServeError> {
    let mut b = [0u8; 24];
    getrandom::fill(&mut b).map_err(|e| ServeError::Token(e.to_string()))?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

impl Server {
    /// Binds `config.host:config.port`.
    pub fn bind(config: &Config, lib: Arc<Library>) -> Result<Server, ServeError> {
        let token = match &config.token {
            Some(t) => {
                let ok = (8..=128).contains(&t.len())
                    && t.bytes()
                        .all(|c| c.is_ascii_alphanumeric() || c == b'-' || c == b'_');
                if !ok {
                    return Err(ServeError::BadToken);
                }
                t.clone()
            }
            None => random_token()?,
        };
        // An IPv6 literal needs its brackets in a socket address.
        let addr = if config.host.contains(':') && !config.host.starts_with('[') {
            format!("[{}]:{}", config.host, config.port)
        } else {
            format!("{}:{}", config.host, config.port)
        };
        let listener = TcpListener::bind(&addr).map_err(|source| ServeError::Bind {
            addr: addr.clone(),
            source,
        })?;
        Ok(Server {
            listener,
            token: token.into(),
            lib,
            limits: config.limits,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    pub fn token(&self) -> &str {
        &self.token
    }

    /// The page's URL with its token, as a browser on this machine opens it.
    pub fn url(&self) -> std::io::Result<String> {
        let a = self.local_addr()?;
        let host = match a.ip() {
            ip if ip.is_unspecified() || ip.is_loopback() => "127.0.0.1".to_string(),
            std::net::IpAddr::V6(ip) => format!("[{ip}]"),
            ip => ip.to_string(),
        };
        Ok(format!("http://{host}:{}/?token={}", a.port(), self.token))
    }

    /// Answers connections until the process ends. A connection's thread
    /// that fails (or panics) ends that connection only.
    pub fn run(self) -> ! {
        let open = Arc::new(AtomicUsize::new(0));
        let sessions = Arc::new(AtomicUsize::new(0));
        let mut id = 0u64;
        loop {
            let stream = match self.listener.accept() {
                Ok((s, _)) => s,
                Err(e) => {
                    log(0, &format!("accept failed: {e}"));
                    std::thread::sleep(std::time::Duration::from_millis(50));
                    continue;
                }
            };
            id += 1;
            if open.load(Ordering::SeqCst) >= self.limits.connections {
                let mut s = stream;
                refuse(&mut s, "503 Service Unavailable", "too many connections");
                continue;
            }
            let ctx = Ctx {
                id,
                token: self.token.clone(),
                lib: self.lib.clone(),
                limits: self.limits,
                loopback: self
                    .listener
                    .local_addr()
                    .is_ok_and(|a| a.ip().is_loopback()),
                sessions: sessions.clone(),
                open: Guard::new(open.clone()),
            };
            let spawned = std::thread::Builder::new()
                .name(format!("ndfi-serve-{id}"))
                .spawn(move || {
                    let peer = stream.peer_addr().ok();
                    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        ctx.handle(stream)
                    }));
                    if r.is_err() {
                        log(id, &format!("connection from {peer:?} ended by a panic"));
                    }
                });
            if let Err(e) = spawned {
                log(id, &format!("cannot start a thread: {e}"));
            }
        }
    }
}

/// Counts a live connection or session while held.
struct Guard(Arc<AtomicUsize>);

impl Guard {
    fn new(n: Arc<AtomicUsize>) -> Guard {
        n.fetch_add(1, Ordering::SeqCst);
        Guard(n)
    }
}

impl Drop for Guard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// What one connection's thread holds.
struct Ctx {
    id: u64,
    token: Arc<str>,
    lib: Arc<Library>,
    limits: Limits,
    /// Bound to a loopback address: the Host check applies.
    loopback: bool,
    sessions: Arc<AtomicUsize>,
    #[allow(dead_code)] // held for its Drop
    open: Guard,
}

impl Ctx {
    fn handle(self, mut stream: TcpStream) {
        let req = match read_head(&mut stream) {
            Ok(r) => r,
            Err(HeadError::TooLarge) => {
                log(self.id, "request head too large: refused");
                return refuse(
                    &mut stream,
                    "431 Request Header Fields Too Large",
                    "head too large",
                );
            }
            Err(HeadError::Malformed(why)) => {
                log(self.id, &format!("malformed request ({why}): refused"));
                return refuse(&mut stream, "400 Bad Request", why);
            }
            // Closed or timed out: nothing to answer.
            Err(HeadError::Io(_)) => return,
        };
        if req.method != "GET" {
            return refuse(&mut stream, "405 Method Not Allowed", "only GET");
        }
        if self.loopback && !host_is_local(&req) {
            log(
                self.id,
                &format!("Host {:?} refused on a loopback server", req.header("host")),
            );
            return refuse(
                &mut stream,
                "403 Forbidden",
                "this server answers localhost only",
            );
        }
        if !self.authorized(&req) {
            log(self.id, &format!("{} without the token: 403", req.path));
            return refuse(
                &mut stream,
                "403 Forbidden",
                "the URL's token is needed (ndfi serve printed it)",
            );
        }
        let cookie = (
            "Set-Cookie",
            format!(
                "{}={}; Path=/; HttpOnly; SameSite=Strict",
                self.cookie_name(&stream),
                self.token
            ),
        );
        let csp = (
            "Content-Security-Policy",
            "default-src 'self'; script-src 'self' 'unsafe-inline'; img-src 'self' blob: data:; \
             connect-src 'self' ws: wss:; style-src 'self' 'unsafe-inline'"
                .to_string(),
        );
        let r = match req.path.as_str() {
            "/" | "/index.html" => respond(
                &mut stream,
                "200 OK",
                "text/html; charset=utf-8",
                &[cookie, csp],
                PAGE_HTML.as_bytes(),
            ),
            "/view.js" => respond(
                &mut stream,
                "200 OK",
                "text/javascript; charset=utf-8",
                &[],
                VIEW_JS.as_bytes(),
            ),
            "/ws" if req.is_upgrade() => return self.upgrade(stream, &req),
            _ => {
                refuse(&mut stream, "404 Not Found", "no such page");
                Ok(())
            }
        };
        if let Err(e) = r {
            log(self.id, &format!("{}: {e}", req.path));
        }
    }

    /// One cookie a port, so two servers on one host keep their tokens.
    fn cookie_name(&self, stream: &TcpStream) -> String {
        let port = stream.local_addr().map(|a| a.port()).unwrap_or(0);
        format!("ndfi-token-{port}")
    }

    /// Whether the request presents the token (compared in constant time).
    fn authorized(&self, req: &Request) -> bool {
        let from_header = req
            .header("authorization")
            .and_then(|v| v.strip_prefix("token "));
        let port = req
            .header("host")
            .and_then(|h| h.rsplit_once(':'))
            .map(|(_, p)| p);
        let cookie = port.and_then(|p| req.cookie(&format!("ndfi-token-{p}")));
        [req.query_param("token"), from_header, cookie]
            .into_iter()
            .flatten()
            .any(|t| same(t.as_bytes(), self.token.as_bytes()))
    }

    fn upgrade(self, mut stream: TcpStream, req: &Request) {
        if let Err(why) = origin_ok(req) {
            log(self.id, &format!("socket refused: {why}"));
            return refuse(&mut stream, "403 Forbidden", &why);
        }
        let Some(key) = req.header("sec-websocket-key") else {
            return refuse(&mut stream, "400 Bad Request", "no Sec-WebSocket-Key");
        };
        if req.header("sec-websocket-version") != Some("13") {
            return refuse(
                &mut stream,
                "426 Upgrade Required",
                "WebSocket version 13 only",
            );
        }
        if self.sessions.load(Ordering::SeqCst) >= self.limits.sessions {
            log(self.id, "socket refused: too many viewers");
            return refuse(
                &mut stream,
                "503 Service Unavailable",
                "too many viewers: close a tab",
            );
        }
        let _session = Guard::new(self.sessions.clone());
        let accept = tungstenite::handshake::derive_accept_key(key.as_bytes());
        let head = format!(
            "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Accept: {accept}\r\n\r\n"
        );
        if stream.write_all(head.as_bytes()).is_err() {
            return;
        }
        let peer = stream.peer_addr().map_or("?".into(), |a| a.to_string());
        log(self.id, &format!("viewer connected from {peer}"));
        let why = client::run(self.id, stream, &self.lib, &self.limits);
        log(self.id, &format!("viewer left: {why}"));
    }
}

/// A socket's `Origin` must name the host the page was served from (the
/// `Host` header), as Jupyter checks it: another site's script cannot
/// drive the viewer even if it guessed the token.
fn origin_ok(req: &Request) -> Result<(), String> {
    // Required, unlike Jupyter: a client without one is no browser tab of
    // the page, and need not pretend to be.
    let origin = req.header("origin").ok_or("no Origin header")?;
    let host = req.header("host").ok_or("no Host header")?;
    let rest = origin
        .strip_prefix("http://")
        .or_else(|| origin.strip_prefix("https://"))
        .ok_or_else(|| format!("origin {origin:?} is not http(s)"))?;
    if rest.eq_ignore_ascii_case(host) {
        Ok(())
    } else {
        Err(format!("origin {origin:?} is not this server ({host})"))
    }
}

/// Whether the `Host` header names this machine's loopback: a server bound
/// there answers no other name, so a page of another site that a DNS
/// rebinding pointed at 127.0.0.1 cannot reach it.
fn host_is_local(req: &Request) -> bool {
    let Some(host) = req.header("host") else {
        return false;
    };
    let name = match host.rsplit_once(':') {
        // `[::1]:8750`, `localhost:8750`; a bare `[::1]` or name too.
        Some((n, p)) if p.bytes().all(|c| c.is_ascii_digit()) && !n.ends_with(':') => n,
        _ => host,
    };
    matches!(
        name.to_ascii_lowercase().as_str(),
        "localhost" | "127.0.0.1" | "[::1]"
    ) || name.ends_with(".localhost")
}

/// Constant-time equality of two byte strings.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// One line to stderr, with the connection's number.
pub(crate) fn log(id: u64, what: &str) {
    let _ = writeln!(std::io::stderr(), "ndfi serve [{id}]: {what}");
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(headers: &[(&str, &str)]) -> Request {
        Request {
            method: "GET".into(),
            path: "/ws".into(),
            query: String::new(),
            headers: headers
                .iter()
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect(),
        }
    }

    #[test]
    fn only_the_pages_own_origin_may_open_the_socket() {
        let host = ("host", "127.0.0.1:8750");
        assert!(origin_ok(&req(&[host])).is_err(), "an Origin is required");
        assert!(origin_ok(&req(&[host, ("origin", "http://127.0.0.1:8750")])).is_ok());
        for bad in [
            "http://evil.example",
            "http://127.0.0.1:8751",
            "null",
            "file://",
        ] {
            assert!(origin_ok(&req(&[host, ("origin", bad)])).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_loopback_server_answers_local_names_only() {
        for ok in [
            "127.0.0.1:8750",
            "localhost:1",
            "[::1]:8750",
            "LOCALHOST",
            "a.localhost:2",
        ] {
            assert!(host_is_local(&req(&[("host", ok)])), "{ok}");
        }
        for bad in [
            "evil.example:8750",
            "127.0.0.2:8750",
            "10.0.0.1",
            "localhost.evil.example",
        ] {
            assert!(!host_is_local(&req(&[("host", bad)])), "{bad}");
        }
        assert!(!host_is_local(&req(&[])));
    }

    #[test]
    fn token_comparison_needs_every_byte() {
        assert!(same(b"abcdef", b"abcdef"));
        assert!(!same(b"abcdef", b"abcdeg"));
        assert!(!same(b"abc", b"abcdef"));
        let t = random_token().unwrap();
        assert_eq!(t.len(), 48);
        assert_ne!(t, random_token().unwrap());
    }
}
