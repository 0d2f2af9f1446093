//! A minimal WebDriver BiDi client for headless Firefox, for the browser test of report.html:
//! no crate beyond serde_json.
//!
//! Firefox started with `--remote-debugging-port=0` picks a free port and prints
//! "WebDriver BiDi listening on ws://127.0.0.1:PORT" on stderr; the client opens a WebSocket
//! to `/session` (RFC 6455: the upgrade handshake, masked client frames, unmasked server
//! frames, fragments joined) and speaks the protocol of <https://w3c.github.io/webdriver-bidi/>:
//! `session.new`, `browsingContext.navigate`, `script.evaluate` (its typed remote values turned
//! back into JSON), `input.performActions`, and `log.entryAdded` events for console errors.
#![allow(dead_code)]

use serde_json::{json, Map, Value};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::{Duration, Instant};

/// Firefox: `$ORIFICE_FIREFOX`, else `firefox-esr` or `firefox` on PATH.
pub fn find_firefox() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ORIFICE_FIREFOX") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    for dir in std::env::split_paths(&path) {
        for n in ["firefox-esr", "firefox"] {
            let p = dir.join(n);
            if p.is_file() {
                return Some(p);
            }
        }
    }
    None
}

const TIMEOUT: Duration = Duration::from_secs(60);

/// A headless Firefox and its first tab.
pub struct Firefox {
    child: Child,
    socket: TcpStream,
    from_browser: Receiver<Value>,
    next_id: u64,
    context: String,
    /// Every event received so far, in order.
    pub events: Vec<Value>,
    _profile: tempfile::TempDir,
}

impl Firefox {
    /// Start `binary` headless with an empty profile and open a BiDi session on its tab.
    pub fn launch(binary: &Path) -> Result<Self, String> {
        let profile = tempfile::tempdir().map_err(|e| e.to_string())?;
        let mut child = Command::new(binary)
            .args(["--headless", "--no-remote", "--remote-debugging-port=0"])
            .arg("--profile")
            .arg(profile.path())
            .args(["--width=1280", "--height=900", "about:blank"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", binary.display()))?;
        let stderr = child.stderr.take().expect("piped");
        let (port_tx, port_rx) = channel();
        std::thread::spawn(move || {
            // Keep reading (and dropping) the browser's chatter, so it never blocks on a pipe.
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(at) = line.find("ws://127.0.0.1:") {
                    let port: String = line[at + 15..]
                        .chars()
                        .take_while(char::is_ascii_digit)
                        .collect();
                    let _ = port_tx.send(port);
                }
            }
        });
        let port = port_rx
            .recv_timeout(TIMEOUT)
            .map_err(|_| "Firefox never said where WebDriver BiDi listens".to_string())?;
        let mut socket =
            TcpStream::connect(format!("127.0.0.1:{port}")).map_err(|e| e.to_string())?;
        handshake(&mut socket, &port)?;
        let mut reader = socket.try_clone().map_err(|e| e.to_string())?;
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            while let Ok(text) = read_message(&mut reader) {
                if let Ok(v) = serde_json::from_str::<Value>(&text) {
                    if tx.send(v).is_err() {
                        return;
                    }
                }
            }
        });
        let mut f = Firefox {
            child,
            socket,
            from_browser: rx,
            next_id: 0,
            context: String::new(),
            events: Vec::new(),
            _profile: profile,
        };
        f.call("session.new", json!({"capabilities": {}}))?;
        f.call("session.subscribe", json!({"events": ["log.entryAdded"]}))?;
        let tree = f.call("browsingContext.getTree", json!({}))?;
        f.context = tree["contexts"][0]["context"]
            .as_str()
            .ok_or("no browsing context")?
            .to_string();
        Ok(f)
    }

    /// Send a command and wait for its result, keeping the events that arrive meanwhile.
    pub fn call(&mut self, method: &str, params: Value) -> Result<Value, String> {
        self.next_id += 1;
        let id = self.next_id;
        let text = json!({"id": id, "method": method, "params": params}).to_string();
        write_message(&mut self.socket, text.as_bytes()).map_err(|e| e.to_string())?;
        let deadline = Instant::now() + TIMEOUT;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let msg = self
                .from_browser
                .recv_timeout(left)
                .map_err(|_| format!("no answer to {method}"))?;
            if msg["id"] == id {
                return match msg["type"].as_str() {
                    Some("success") => Ok(msg["result"].clone()),
                    _ => Err(format!("{method}: {msg}")),
                };
            }
            self.events.push(msg);
        }
    }

    /// Load `url` and wait for its load event.
    pub fn navigate(&mut self, url: &str) -> Result<(), String> {
        let context = self.context.clone();
        self.call(
            "browsingContext.navigate",
            json!({"context": context, "url": url, "wait": "complete"}),
        )
        .map(drop)
    }

    /// Reload the page and wait for its load event.
    pub fn reload(&mut self) -> Result<(), String> {
        let context = self.context.clone();
        self.call(
            "browsingContext.reload",
            json!({"context": context, "wait": "complete"}),
        )
        .map(drop)
    }

    /// Evaluate a JavaScript expression in the page (awaiting a promise) and return its value.
    pub fn eval(&mut self, expression: &str) -> Result<Value, String> {
        let context = self.context.clone();
        let r = self.call(
            "script.evaluate",
            json!({"expression": expression, "target": {"context": context},
                   "awaitPromise": true, "resultOwnership": "none"}),
        )?;
        match r["type"].as_str() {
            Some("success") => Ok(plain(&r["result"])),
            _ => Err(format!("{expression}: {}", r["exceptionDetails"])),
        }
    }

    /// A mouse click at viewport coordinates (CSS px).
    pub fn click(&mut self, x: f64, y: f64) -> Result<(), String> {
        let context = self.context.clone();
        self.call(
            "input.performActions",
            json!({"context": context, "actions": [{
            "type": "pointer", "id": "mouse", "parameters": {"pointerType": "mouse"},
            "actions": [
                {"type": "pointerMove", "x": x.round() as i64, "y": y.round() as i64},
                {"type": "pointerDown", "button": 0},
                {"type": "pointerUp", "button": 0}
            ]}]}),
        )
        .map(drop)
    }

    /// Press and release a key: a character, or `ArrowDown`/`ArrowUp`.
    pub fn key(&mut self, key: &str) -> Result<(), String> {
        let value = match key {
            "ArrowDown" => "\u{E015}",
            "ArrowUp" => "\u{E013}",
            k => k,
        };
        let context = self.context.clone();
        self.call(
            "input.performActions",
            json!({"context": context, "actions": [{
                "type": "key", "id": "keyboard",
                "actions": [{"type": "keyDown", "value": value}, {"type": "keyUp", "value": value}]
            }]}),
        )
        .map(drop)
    }

    /// Console errors and uncaught exceptions of the page so far.
    pub fn errors(&mut self) -> Vec<String> {
        while let Ok(v) = self.from_browser.try_recv() {
            self.events.push(v);
        }
        self.events
            .iter()
            .filter(|e| e["method"] == "log.entryAdded" && e["params"]["level"] == "error")
            .map(|e| e["params"]["text"].to_string())
            .collect()
    }
}

impl Drop for Firefox {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A BiDi remote value as plain JSON: strings, numbers, booleans, null, arrays and objects.
fn plain(v: &Value) -> Value {
    let inner = &v["value"];
    match v["type"].as_str() {
        Some("string") | Some("boolean") => inner.clone(),
        // NaN and the infinities come as strings; the tests never expect them.
        Some("number") => inner.clone(),
        Some("array") | Some("set") => Value::Array(
            inner
                .as_array()
                .map(|a| a.iter().map(plain).collect())
                .unwrap_or_default(),
        ),
        Some("object") | Some("map") => {
            let mut m = Map::new();
            for pair in inner.as_array().into_iter().flatten() {
                if let (Some(k), Some(val)) = (pair[0].as_str(), pair.get(1)) {
                    m.insert(k.to_string(), plain(val));
                }
            }
            Value::Object(m)
        }
        _ => Value::Null,
    }
}

/// The client half of the WebSocket opening handshake (RFC 6455 §4.1).
fn handshake(socket: &mut TcpStream, port: &str) -> Result<(), String> {
    // The key only has to be 16 bytes, base64; the server's answer is not checked further.
    let key = orifice::export::base64(b"orifice-bidi-key");
    let request = format!(
        "GET /session HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n\
         Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
    );
    socket
        .write_all(request.as_bytes())
        .map_err(|e| e.to_string())?;
    let mut head = Vec::new();
    let mut byte = [0u8; 1];
    while !head.ends_with(b"\r\n\r\n") {
        socket.read_exact(&mut byte).map_err(|e| e.to_string())?;
        head.push(byte[0]);
    }
    let head = String::from_utf8_lossy(&head);
    if !head.starts_with("HTTP/1.1 101") {
        return Err(format!("WebSocket upgrade refused: {head}"));
    }
    Ok(())
}

/// One text message, as a single masked frame (clients must mask, RFC 6455 §5.3).
fn write_message(socket: &mut TcpStream, payload: &[u8]) -> std::io::Result<()> {
    let mut frame = vec![0x81u8]; // FIN, text
    let n = payload.len();
    match n {
        0..=125 => frame.push(0x80 | n as u8),
        126..=65535 => {
            frame.push(0x80 | 126);
            frame.extend_from_slice(&(n as u16).to_be_bytes());
        }
        _ => {
            frame.push(0x80 | 127);
            frame.extend_from_slice(&(n as u64).to_be_bytes());
        }
    }
    let mask = [0x5a, 0x17, 0xc3, 0x9e];
    frame.extend_from_slice(&mask);
    frame.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
    socket.write_all(&frame)
}

/// The next whole text message from the server, fragments joined; control frames skipped.
fn read_message(socket: &mut TcpStream) -> std::io::Result<String> {
    let mut message = Vec::new();
    loop {
        let mut head = [0u8; 2];
        socket.read_exact(&mut head)?;
        let (fin, opcode) = (head[0] & 0x80 != 0, head[0] & 0x0f);
        let mut len = u64::from(head[1] & 0x7f);
        if len == 126 {
            let mut b = [0u8; 2];
            socket.read_exact(&mut b)?;
            len = u64::from(u16::from_be_bytes(b));
        } else if len == 127 {
            let mut b = [0u8; 8];
            socket.read_exact(&mut b)?;
            len = u64::from_be_bytes(b);
        }
        let mut payload = vec![0u8; len as usize];
        socket.read_exact(&mut payload)?;
        match opcode {
            0x8 => return Err(std::io::ErrorKind::ConnectionAborted.into()),
            0x9 | 0xA => continue, // ping, pong: Firefox does not ping an idle client
            _ => message.extend_from_slice(&payload),
        }
        if fin {
            return Ok(String::from_utf8_lossy(&message).into_owned());
        }
    }
}
