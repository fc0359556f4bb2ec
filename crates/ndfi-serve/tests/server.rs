//! `ndfi serve` over real sockets: the token and the origin, frames until
//! rest that equal the session's own image, the newest camera winning over
//! a flood, and hostile clients that end only themselves.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

use ndfi::live::session::{Library, Session};
use ndfi::live::shading::to_rgba8;
use ndfi::live::state::{DataSource, ViewState};
use ndfi::ndf::LiveParams;
use ndfi::particles::synth::SynthKind;
use ndfi_serve::{Config, Limits, Server, WINDOW};
use serde_json::{json, Value};
use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

const TOKEN: &str = "test-token-0123456789";

fn library() -> Arc<Library> {
    static LIB: OnceLock<Arc<Library>> = OnceLock::new();
    LIB.get_or_init(|| {
        let set = SynthKind::parse("sphere-checker", 4000)
            .unwrap()
            .generate(3);
        let params = LiveParams {
            bins: 4,
            spp: 3,
            ..LiveParams::default()
        };
        let data = DataSource {
            path: "sphere.mmpld".into(),
            ..DataSource::default()
        };
        Arc::new(Library::from_set(set, data, params, ViewState::default()).unwrap())
    })
    .clone()
}

/// One server for the whole test binary, on a free port.
fn server() -> SocketAddr {
    static ADDR: OnceLock<SocketAddr> = OnceLock::new();
    *ADDR.get_or_init(|| {
        let config = Config {
            port: 0,
            token: Some(TOKEN.into()),
            limits: Limits {
                sessions: 16,
                ..Limits::default()
            },
            ..Config::default()
        };
        let server = Server::bind(&config, library()).unwrap();
        let addr = server.local_addr().unwrap();
        assert!(addr.ip().is_loopback(), "binds 127.0.0.1 by default");
        std::thread::spawn(move || server.run());
        addr
    })
}

/// The status code of a raw request's answer.
fn status_of(addr: SocketAddr, request: &[u8]) -> (u16, String) {
    let mut s = TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    s.write_all(request).unwrap();
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    // To the end, or to the head's end of a switch to a socket (which
    // stays open).
    while let Ok(n @ 1..) = s.read(&mut buf) {
        out.extend_from_slice(&buf[..n]);
        if out.starts_with(b"HTTP/1.1 101") && out.windows(4).any(|w| w == b"\r\n\r\n") {
            break;
        }
    }
    let text = String::from_utf8_lossy(&out).to_string();
    let code = text
        .split(' ')
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or(0);
    (code, text)
}

fn get(addr: SocketAddr, target: &str) -> (u16, String) {
    status_of(
        addr,
        format!("GET {target} HTTP/1.1\r\nHost: {addr}\r\n\r\n").as_bytes(),
    )
}

type Ws = WebSocket<TcpStream>;

/// A socket to the server; `origin` as a browser would send it.
fn connect(addr: SocketAddr, token: Option<&str>, origin: Option<&str>) -> Result<Ws, String> {
    let url = match token {
        Some(t) => format!("ws://{addr}/ws?token={t}"),
        None => format!("ws://{addr}/ws"),
    };
    let mut req = url.into_client_request().unwrap();
    if let Some(o) = origin {
        req.headers_mut().insert("Origin", o.parse().unwrap());
    }
    if origin.is_none() {
        // Without one the server refuses; `None` means "as the page's tab".
        req.headers_mut()
            .insert("Origin", format!("http://{addr}").parse().unwrap());
    }
    let stream = TcpStream::connect(addr).unwrap();
    stream
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    match tungstenite::client(req, stream) {
        Ok((ws, _)) => Ok(ws),
        Err(tungstenite::HandshakeError::Failure(tungstenite::Error::Http(r))) => {
            Err(format!("HTTP {}", r.status().as_u16()))
        }
        Err(e) => Err(e.to_string()),
    }
}

fn send(ws: &mut Ws, v: Value) {
    ws.send(Message::text(v.to_string())).unwrap();
}

/// A frame's header and image.
fn split(bytes: &[u8]) -> (Value, Vec<u8>) {
    let n = u32::from_le_bytes(bytes[..4].try_into().unwrap()) as usize;
    let header: Value = serde_json::from_slice(&bytes[4..4 + n]).unwrap();
    (header, bytes[4 + n..].to_vec())
}

/// Reads until a text message of `kind` arrives.
fn text_of(ws: &mut Ws, kind: &str) -> Value {
    loop {
        if let Message::Text(t) = ws.read().unwrap() {
            let v: Value = serde_json::from_str(t.as_str()).unwrap();
            if v["type"] == kind {
                return v;
            }
        }
    }
}

/// Reads frames, acknowledging each, until one at rest (lossless).
fn until_rest(ws: &mut Ws) -> (Value, Vec<u8>, usize) {
    let mut n = 0;
    loop {
        if let Message::Binary(b) = ws.read().unwrap() {
            let (h, img) = split(&b);
            n += 1;
            send(ws, json!({"ack": h["seq"]}));
            if h["format"] == "png" {
                assert_eq!(h["settled"], true);
                return (h, img, n);
            }
            assert_eq!(&img[..2], &[0xff, 0xd8], "a moving frame is a JPEG");
        }
    }
}

#[test]
fn page_module_and_socket_need_the_token_and_the_pages_origin() {
    let addr = server();
    assert_eq!(get(addr, "/").0, 403);
    assert_eq!(get(addr, "/?token=wrong-token-0123456789").0, 403);
    assert_eq!(get(addr, "/view.js").0, 403);
    let (code, page) = get(addr, &format!("/?token={TOKEN}"));
    assert_eq!(code, 200);
    assert!(page.contains("./view.js") && page.contains("Set-Cookie: ndfi-token-"));
    let (code, js) = get(addr, &format!("/view.js?token={TOKEN}"));
    assert_eq!(code, 200);
    assert!(js.contains("export default { render }"));
    // The cookie the page set serves as the token.
    let port = addr.port();
    let (code, _) = status_of(
        addr,
        format!(
            "GET /view.js HTTP/1.1\r\nHost: {addr}\r\nCookie: ndfi-token-{port}={TOKEN}\r\n\r\n"
        )
        .as_bytes(),
    );
    assert_eq!(code, 200);
    // No request names a file.
    assert_eq!(
        get(addr, &format!("/../../etc/passwd?token={TOKEN}")).0,
        404
    );
    assert_eq!(
        status_of(
            addr,
            format!("POST /?token={TOKEN} HTTP/1.1\r\n\r\n").as_bytes()
        )
        .0,
        405
    );
    assert_eq!(connect(addr, None, None).err().as_deref(), Some("HTTP 403"));
    assert_eq!(
        connect(addr, Some("nope-nope-nope"), None).err().as_deref(),
        Some("HTTP 403")
    );
    let evil = connect(addr, Some(TOKEN), Some("http://evil.example"));
    assert_eq!(evil.err().as_deref(), Some("HTTP 403"));
    // A socket without an Origin, and a page asked for by another name (a
    // DNS rebinding), are refused with the token.
    let ws_head = |origin: &str| {
        format!(
            "GET /ws?token={TOKEN} HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\n\
             Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
             Sec-WebSocket-Version: 13\r\n{origin}\r\n"
        )
    };
    assert_eq!(status_of(addr, ws_head("").as_bytes()).0, 403);
    let with = ws_head(&format!("Origin: http://{addr}\r\n"));
    assert_eq!(status_of(addr, with.as_bytes()).0, 101);
    let rebound = format!(
        "GET /?token={TOKEN} HTTP/1.1\r\nHost: evil.example:{}\r\n\r\n",
        addr.port()
    );
    assert_eq!(status_of(addr, rebound.as_bytes()).0, 403);
    let own = format!("http://{addr}");
    assert!(connect(addr, Some(TOKEN), Some(&own)).is_ok());
}

#[test]
fn frames_refine_to_the_sessions_resting_image_and_the_newest_camera_wins() {
    let addr = server();
    let mut ws = connect(addr, Some(TOKEN), None).unwrap();
    send(&mut ws, json!({"type": "hello"}));
    let hello = text_of(&mut ws, "hello");
    assert_eq!(hello["kind"], "live");
    assert_eq!(hello["particles"], library().particle_count().unwrap());
    let msg = json!({"canvas": [72, 40], "view": [10.0, 20.0], "options": {"--exposure": "0.5"}});
    send(&mut ws, msg.clone());
    let (h, png, frames) = until_rest(&mut ws);
    assert!(frames >= 2, "a first round, then refinement");
    assert_eq!(h["state"]["view"], json!([10.0, 20.0]));
    // The resting frame is exactly the session's own image of that state.
    let mut s = Session::new(library());
    s.apply(&msg).unwrap();
    let want = to_rgba8(s.resting_image().unwrap());
    let got = image::load_from_memory(&png).unwrap().to_rgba8();
    assert_eq!(got.dimensions(), (40, 40));
    assert!(
        got.as_raw() == &want,
        "the resting PNG differs from the session's image"
    );
    assert!(h["command"].as_str().unwrap().contains("--view 10,20"));

    // A flood of cameras, never acknowledged: at most WINDOW frames come.
    // A burst, then a camera every 10 ms: a server that rendered each one
    // would send dozens of frames meanwhile.
    let last = 400;
    for i in 0..=last {
        send(&mut ws, json!({"view": [i as f64 * 0.25, 20.0]}));
        if i >= last - 40 {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let mut got_frames = Vec::new();
    ws.get_mut()
        .set_read_timeout(Some(Duration::from_millis(700)))
        .unwrap();
    while let Ok(m) = ws.read() {
        if let Message::Binary(b) = m {
            got_frames.push(split(&b).0);
        }
    }
    assert!(
        got_frames.len() <= WINDOW as usize,
        "{} frames queued for a viewer that acknowledged none",
        got_frames.len()
    );
    ws.get_mut()
        .set_read_timeout(Some(Duration::from_secs(30)))
        .unwrap();
    for h in &got_frames {
        send(&mut ws, json!({"ack": h["seq"]}));
    }
    // The image comes to rest at the last camera sent (within the window
    // already, for a view this small, or after it).
    let newest = json!([last as f64 * 0.25, 20.0]);
    let rest = match got_frames.last() {
        Some(h) if h["format"] == "png" && h["state"]["view"] == newest => h.clone(),
        _ => until_rest(&mut ws).0,
    };
    assert_eq!(rest["state"]["view"], newest);
}

/// The resident memory of this process, in MiB.
fn rss_mib() -> f64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    let pages: f64 = statm.split(' ').nth(1).unwrap().parse().unwrap();
    pages * 4096.0 / (1 << 20) as f64
}

#[test]
fn hostile_clients_end_only_themselves() {
    let addr = server();
    let mut good = connect(addr, Some(TOKEN), None).unwrap();
    send(&mut good, json!({"canvas": [48, 48]}));
    until_rest(&mut good);
    let rss0 = rss_mib();
    let t0 = Instant::now();
    for round in 0..3 {
        // Not HTTP, a head without end, a head too large.
        assert_eq!(
            status_of(addr, b"\x16\x03\x01\x02\x00garbage\r\n\r\n").0,
            400
        );
        let big = format!("GET / HTTP/1.1\r\nX: {}\r\n\r\n", "a".repeat(20 << 10));
        assert_eq!(status_of(addr, big.as_bytes()).0, 431);
        // Messages that are malformed or out of range: answered, ignored.
        let mut bad = connect(addr, Some(TOKEN), None).unwrap();
        for m in [
            "not json",
            "[1,2,3]",
            r#"{"canvas": [0, 99999]}"#,
            r#"{"canvas": [1.5, 2]}"#,
            r#"{"zoom": 1e300}"#,
            r#"{"view": ["a", 1]}"#,
            r#"{"bogus": 1}"#,
            r#"{"options": {"--env": "/etc/passwd"}}"#,
            r#"{"options": {"--color-by": "no-such-column"}}"#,
            r#"{"options": {"--radius": "2"}}"#,
            r#"{"ack": 99999}"#,
        ] {
            bad.send(Message::text(m)).unwrap();
        }
        bad.send(Message::binary(vec![0u8; 1000])).unwrap();
        let mut errors = 0;
        while errors < 10 {
            if let Message::Text(t) = bad.read().unwrap() {
                let v: Value = serde_json::from_str(t.as_str()).unwrap();
                if v["type"] == "error" {
                    errors += 1;
                }
            }
        }
        // Still served after all that.
        send(&mut bad, json!({"canvas": [32, 32]}));
        until_rest(&mut bad);
        if round == 0 {
            // A flood of garbage: answered for the first few and then every
            // 100th only, so a viewer that never reads cannot make the
            // server write without end.
            let mut flood = connect(addr, Some(TOKEN), None).unwrap();
            for i in 0..2000 {
                flood.send(Message::text(format!("garbage {i}"))).unwrap();
            }
            send(&mut flood, json!({"type": "hello"}));
            let mut replies = 0;
            loop {
                if let Message::Text(t) = flood.read().unwrap() {
                    let v: Value = serde_json::from_str(t.as_str()).unwrap();
                    if v["type"] == "hello" {
                        break;
                    }
                    replies += 1;
                }
            }
            assert_eq!(replies, 10 + 2000 / 100, "errors told");
        }
        // A message too large closes that viewer only.
        let mut huge = connect(addr, Some(TOKEN), None).unwrap();
        let _ = huge.send(Message::text("x".repeat(1 << 20)));
        let closed = (0..100).any(|_| huge.read().is_err());
        assert!(closed, "an oversized message must close its socket");
        // A viewer that leaves mid-frame.
        let mut gone = connect(addr, Some(TOKEN), None).unwrap();
        send(
            &mut gone,
            json!({"canvas": [900, 700], "view": [round as f64, 5.0]}),
        );
        drop(gone);
        // The first viewer is unaffected.
        send(&mut good, json!({"view": [40.0 + round as f64, 10.0]}));
        let (h, _, _) = until_rest(&mut good);
        assert_eq!(h["state"]["view"][0], 40.0 + round as f64);
    }
    let grown = rss_mib() - rss0;
    eprintln!(
        "hostile rounds: {:.1} s, resident memory grew {grown:.0} MiB",
        t0.elapsed().as_secs_f64()
    );
    assert!(
        grown < 400.0,
        "memory grew {grown:.0} MiB over hostile clients"
    );
}
