//! The little HTTP this server speaks: one GET a connection, its head read
//! with a bound on size and time, answered and closed (or upgraded to a
//! WebSocket).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

/// Most bytes of a request head (request line and headers).
pub const MAX_HEAD: usize = 16 << 10;
/// How long a client may take to send its head.
pub const HEAD_TIMEOUT: Duration = Duration::from_secs(10);

/// A request head.
#[derive(Debug)]
pub struct Request {
    pub method: String,
    /// The path without the query.
    pub path: String,
    pub query: String,
    /// Header names in lower case, in order.
    pub headers: Vec<(String, String)>,
}

impl Request {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }

    /// A query parameter's value (percent-decoding is not needed: the
    /// token is hexadecimal).
    pub fn query_param(&self, name: &str) -> Option<&str> {
        self.query
            .split('&')
            .filter_map(|kv| kv.split_once('='))
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v)
    }

    /// A cookie's value.
    pub fn cookie(&self, name: &str) -> Option<&str> {
        self.header("cookie")?
            .split(';')
            .filter_map(|kv| kv.trim().split_once('='))
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v)
    }

    /// Whether this asks to become a WebSocket.
    pub fn is_upgrade(&self) -> bool {
        self.header("upgrade")
            .is_some_and(|v| v.eq_ignore_ascii_case("websocket"))
    }
}

/// Why a request head could not be read.
#[derive(Debug)]
pub enum HeadError {
    /// The connection closed or timed out first.
    Io(std::io::Error),
    TooLarge,
    Malformed(&'static str),
}

/// Reads one request head from `stream`, no more than [`MAX_HEAD`] bytes
/// and [`HEAD_TIMEOUT`] in all. Bytes after the head (none, for a GET) are
/// not read.
pub fn read_head(stream: &mut TcpStream) -> Result<Request, HeadError> {
    let start = Instant::now();
    let mut buf = Vec::with_capacity(1024);
    let mut byte = [0u8; 512];
    loop {
        let left = HEAD_TIMEOUT
            .checked_sub(start.elapsed())
            .filter(|d| !d.is_zero())
            .ok_or(HeadError::Io(std::io::ErrorKind::TimedOut.into()))?;
        stream.set_read_timeout(Some(left)).map_err(HeadError::Io)?;
        // Read no further than the head's end could be, so nothing of a
        // WebSocket's first frame is swallowed.
        let want = (MAX_HEAD + 1 - buf.len()).min(byte.len());
        let n = stream.peek(&mut byte[..want]).map_err(HeadError::Io)?;
        if n == 0 {
            return Err(HeadError::Io(std::io::ErrorKind::UnexpectedEof.into()));
        }
        let before = buf.len();
        buf.extend_from_slice(&byte[..n]);
        if let Some(end) = find_end(&buf, before.saturating_sub(3)) {
            // Consume exactly the head.
            let mut head = vec![0u8; end - before];
            stream.read_exact(&mut head).map_err(HeadError::Io)?;
            buf.truncate(end);
            return parse(&buf);
        }
        stream.read_exact(&mut byte[..n]).map_err(HeadError::Io)?;
        if buf.len() > MAX_HEAD {
            return Err(HeadError::TooLarge);
        }
    }
}

/// The end of `\r\n\r\n` in `buf`, searching from `from`.
fn find_end(buf: &[u8], from: usize) -> Option<usize> {
    buf[from..]
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .map(|i| from + i + 4)
}

fn parse(head: &[u8]) -> Result<Request, HeadError> {
    let text = std::str::from_utf8(head).map_err(|_| HeadError::Malformed("not UTF-8"))?;
    let mut lines = text.split("\r\n");
    let line = lines.next().ok_or(HeadError::Malformed("empty"))?;
    let mut parts = line.split(' ');
    let (Some(method), Some(target), Some(version), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(HeadError::Malformed("bad request line"));
    };
    if !version.starts_with("HTTP/1.") {
        return Err(HeadError::Malformed("not HTTP/1.x"));
    }
    let (path, query) = target.split_once('?').unwrap_or((target, ""));
    let mut headers = Vec::new();
    for l in lines.filter(|l| !l.is_empty()) {
        let (n, v) = l
            .split_once(':')
            .ok_or(HeadError::Malformed("bad header line"))?;
        headers.push((n.trim().to_ascii_lowercase(), v.trim().to_string()));
    }
    Ok(Request {
        method: method.into(),
        path: path.into(),
        query: query.into(),
        headers,
    })
}

/// Writes a whole response and closes the connection's write side.
pub fn respond(
    stream: &mut TcpStream,
    status: &str,
    content_type: &str,
    extra: &[(&str, String)],
    body: &[u8],
) -> std::io::Result<()> {
    let mut head = format!(
        "HTTP/1.1 {status}\r\nContent-Type: {content_type}\r\nContent-Length: {}\r\n\
         Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n",
        body.len()
    );
    for (k, v) in extra {
        head += &format!("{k}: {v}\r\n");
    }
    head += "\r\n";
    stream.set_write_timeout(Some(HEAD_TIMEOUT))?;
    stream.write_all(head.as_bytes())?;
    stream.write_all(body)?;
    stream.flush()?;
    let _ = stream.shutdown(std::net::Shutdown::Write);
    Ok(())
}

/// A plain-text error response.
pub fn refuse(stream: &mut TcpStream, status: &str, why: &str) {
    let _ = respond(
        stream,
        status,
        "text/plain; charset=utf-8",
        &[],
        format!("{status}: {why}\n").as_bytes(),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heads_parse_and_bad_ones_are_refused() {
        let r = parse(b"GET /ws?token=ab&x=1 HTTP/1.1\r\nHost: h:1\r\nCookie: a=1; ndfi=z\r\n\r\n")
            .unwrap();
        assert_eq!((r.method.as_str(), r.path.as_str()), ("GET", "/ws"));
        assert_eq!(r.query_param("token"), Some("ab"));
        assert_eq!(r.header("host"), Some("h:1"));
        assert_eq!(r.cookie("ndfi"), Some("z"));
        for bad in [
            &b"GET /\r\n\r\n"[..],
            b"GET / HTTP/1.1 x\r\n\r\n",
            b"GET / SPDY/3\r\n\r\n",
            b"GET / HTTP/1.1\r\nno colon\r\n\r\n",
            b"\xff\xfe / HTTP/1.1\r\n\r\n",
        ] {
            assert!(parse(bad).is_err(), "{:?}", String::from_utf8_lossy(bad));
        }
        assert_eq!(find_end(b"ab\r\n\r\ncd", 0), Some(6));
    }
}
