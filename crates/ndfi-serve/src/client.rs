//! One viewer's socket: messages in, frames out, the newest camera wins.
//!
//! The loop reads every message waiting (up to a bound, so a flood cannot
//! starve rendering), applies them to the session in order, then renders
//! one frame if fewer than [`WINDOW`] are unacknowledged. Frames are never
//! queued: while the viewer is behind, its camera changes merge in the
//! session, and the next frame shows the newest.

use std::io::ErrorKind;
use std::net::TcpStream;
use std::time::Duration;

use ndfi::live::session::{Library, Session};
use serde_json::{json, Value};
use tungstenite::protocol::{Role, WebSocketConfig};
use tungstenite::{Error, Message, WebSocket};

use crate::log;

/// Frames sent and not yet acknowledged at most: one drawn while the next
/// is on its way.
pub const WINDOW: u64 = 2;

/// Bounds on what clients may cost.
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Open connections (page loads and sockets).
    pub connections: usize,
    /// Viewers (sockets) at once; each holds a live NDF of its canvas.
    pub sessions: usize,
    /// Largest message a viewer may send.
    pub message_bytes: usize,
    /// Messages read before the next frame is rendered.
    pub burst: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            connections: 64,
            sessions: 8,
            message_bytes: 64 << 10,
            burst: 512,
        }
    }
}

/// How long an idle viewer's read waits before the loop looks again.
const IDLE_WAIT: Duration = Duration::from_millis(50);
/// A viewer that takes longer than this to accept a frame is gone.
const WRITE_TIMEOUT: Duration = Duration::from_secs(20);
/// Most bytes queued for one viewer.
const MAX_WRITE_BUFFER: usize = 256 << 20;
/// Dropped messages logged in full per viewer; after that, every 100th.
const LOGGED: u64 = 10;

/// Runs one viewer until it leaves; returns why it ended.
pub fn run(id: u64, stream: TcpStream, lib: &std::sync::Arc<Library>, limits: &Limits) -> String {
    let _ = stream.set_nodelay(true);
    if let Err(e) = stream.set_write_timeout(Some(WRITE_TIMEOUT)) {
        return e.to_string();
    }
    let config = WebSocketConfig::default()
        .max_message_size(Some(limits.message_bytes))
        .max_frame_size(Some(limits.message_bytes))
        // Two frames and the replies to a viewer that does not read; past
        // this the viewer is dropped (WriteBufferFull).
        .max_write_buffer_size(MAX_WRITE_BUFFER);
    let mut ws = WebSocket::from_raw_socket(stream, Role::Server, Some(config));
    let mut viewer = Viewer {
        id,
        session: Session::new(lib.clone()),
        sent: 0,
        acked: 0,
        dropped: 0,
    };
    loop {
        // Wait for input only when there is nothing to render (yet: a
        // previewed view rests a moment after the last input).
        let pause = viewer.session.wait();
        let idle =
            !viewer.session.busy() || viewer.sent - viewer.acked >= WINDOW || pause.is_some();
        let timeout = pause.map_or(IDLE_WAIT, |p| p.clamp(Duration::from_millis(1), IDLE_WAIT));
        let s = ws.get_mut();
        let set = s
            .set_nonblocking(!idle)
            .and_then(|_| s.set_read_timeout(idle.then_some(timeout)));
        if let Err(e) = set {
            return e.to_string();
        }
        for _ in 0..limits.burst {
            match ws.read() {
                Ok(Message::Text(t)) => {
                    if let Some(reply) = viewer.message(t.as_str()) {
                        if let Err(e) = send(&mut ws, Message::text(reply.to_string())) {
                            return e;
                        }
                    }
                }
                Ok(Message::Binary(_)) => {
                    if let Some(reply) = viewer.drop_message("a binary message") {
                        if let Err(e) = send(&mut ws, Message::text(reply.to_string())) {
                            return e;
                        }
                    }
                }
                Ok(Message::Close(_)) => return "closed".into(),
                Ok(_) => {}
                Err(Error::Io(e)) if would_block(&e) => break,
                Err(Error::Capacity(e)) => {
                    // The stream cannot be resynchronised after an oversized
                    // frame: this viewer is closed, no other is touched.
                    let _ = ws.close(None);
                    let _ = ws.flush();
                    return format!("message too large ({e}): closed");
                }
                Err(Error::ConnectionClosed | Error::AlreadyClosed) => return "closed".into(),
                Err(e) => return e.to_string(),
            }
            // After the first wait, take what else is there without waiting.
            if let Err(e) = ws.get_mut().set_nonblocking(true) {
                return e.to_string();
            }
        }
        if let Err(e) = flush(&mut ws) {
            return e;
        }
        if viewer.sent - viewer.acked >= WINDOW {
            continue;
        }

        match viewer.session.step() {
            Ok(Some(frame)) => {
                viewer.sent += 1;
                if let Err(e) = send(&mut ws, Message::binary(frame.to_message())) {
                    return e;
                }
            }
            Ok(None) => {}
            Err(e) => {
                // A state that cannot be shaded (an environment that
                // failed): said once; the next message may mend it.
                log(id, &e);
                let msg = json!({"type": "error", "message": e}).to_string();
                if let Err(e) = send(&mut ws, Message::text(msg)) {
                    return e;
                }
            }
        }
    }
}

struct Viewer {
    id: u64,
    session: Session,
    /// Frames sent, and the newest one the viewer acknowledged.
    sent: u64,
    acked: u64,
    dropped: u64,
}

impl Viewer {
    /// Handles one text message; returns the reply, if any.
    fn message(&mut self, text: &str) -> Option<Value> {
        let msg: Value = match serde_json::from_str(text) {
            Ok(v) => v,
            Err(e) => {
                return self.drop_message(&format!("not JSON ({e})"));
            }
        };
        if let Some(seq) = msg.get("ack") {
            match seq.as_u64().filter(|s| *s <= self.sent) {
                Some(s) => self.acked = self.acked.max(s),
                None => {
                    self.drop_message("an ack of no frame sent");
                }
            }
            if msg.as_object().is_some_and(|o| o.len() == 1) {
                return None;
            }
        }
        if msg.get("type").and_then(Value::as_str) == Some("hello") {
            // A page that (re)loads gets the image again, even at rest.
            self.session.resend();
            return Some(self.session.hello());
        }
        match self.session.apply(&msg) {
            Ok(()) => None,
            Err(e) => self.drop_message(&e),
        }
    }

    /// Logs a dropped message, and returns the error to tell the viewer:
    /// both for the first few and then every 100th, so that a viewer that
    /// sends garbage and never reads cannot make the server write without
    /// end.
    fn drop_message(&mut self, why: &str) -> Option<Value> {
        self.dropped += 1;
        let tell = self.dropped <= LOGGED || self.dropped.is_multiple_of(100);
        if tell {
            log(
                self.id,
                &format!("dropped a message ({} so far): {why}", self.dropped),
            );
        }
        tell.then(|| json!({"type": "error", "message": why}))
    }
}

fn would_block(e: &std::io::Error) -> bool {
    matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut)
}

/// Queues `msg` and writes what the socket takes now.
fn send(ws: &mut WebSocket<TcpStream>, msg: Message) -> Result<(), String> {
    match ws.write(msg) {
        Ok(()) => flush(ws),
        Err(Error::Io(e)) if would_block(&e) => Ok(()),
        Err(e) => Err(e.to_string()),
    }
}

/// Writes what is queued; a full socket is not an error (the rest goes on
/// the next turn), a closed one is.
fn flush(ws: &mut WebSocket<TcpStream>) -> Result<(), String> {
    match ws.flush() {
        Ok(()) => Ok(()),
        Err(Error::Io(e)) if would_block(&e) => Ok(()),
        Err(e) => Err(e.to_string()),
    }
}
