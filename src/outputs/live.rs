//! `roboloop run SCENE --live`: the run's Foxglove channels (the `--record` ones) served
//! live over Foxglove's WebSocket protocol (`foxglove.websocket.v1`), so Foxglove's
//! "Open connection" shows the run as it happens.
//!
//! Why our own server on `tungstenite` rather than the `foxglove` SDK crate: the protocol
//! part we need is small (a `serverInfo` and an `advertise` on connect, `subscribe` /
//! `unsubscribe` from the client, binary message frames), the messages already exist as
//! JSON for the recorder, and the SDK would bring an async runtime into a synchronous,
//! deterministic loop. Each client has a thread that owns its socket; the simulation hands
//! it messages through a bounded queue and never waits for it (a slow client misses
//! messages, the run does not slow down for it).
//!
//! The run paces itself against the wall clock (`--pace 1.0`: real time; `--pace max`:
//! as fast as it goes). Pacing only sleeps between ticks: the simulation's results are
//! the same at any pace.

use std::io::ErrorKind;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TrySendError};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::json;
use tungstenite::handshake::server::{Request, Response};
use tungstenite::{Message, WebSocket};

use crate::error::Error;
use crate::outputs::record::FoxgloveSink;

/// The WebSocket subprotocol of Foxglove's protocol.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// Messages a client may fall behind by before it misses some.
const QUEUE: usize = 512;

/// One advertised channel.
#[derive(Clone)]
struct Channel {
    id: u16,
    topic: String,
    schema_name: String,
    schema: String,
}

/// What the simulation sends a client's thread.
enum Outgoing {
    Message {
        channel: u16,
        t_ns: u64,
        json: Arc<Vec<u8>>,
    },
    Close,
}

struct Shared {
    channels: Mutex<Vec<Channel>>,
    clients: Mutex<Vec<SyncSender<Outgoing>>>,
    stop: AtomicBool,
}

/// The live view's server: a [`FoxgloveSink`] that sends to every subscribed client.
pub struct LiveServer {
    addr: SocketAddr,
    shared: Arc<Shared>,
    listener: Option<TcpListener>,
    accept: Option<JoinHandle<()>>,
    pace: Option<f64>,
    started: Option<Instant>,
}

impl LiveServer {
    /// Binds `addr` (`127.0.0.1:8765` by default on the command line). `pace`: simulated
    /// seconds per wall second, or `None` for as fast as the run goes.
    pub fn bind(addr: SocketAddr, pace: Option<f64>) -> Result<Self, Error> {
        let listener = TcpListener::bind(addr).map_err(|e| live_error(addr, e))?;
        let addr = listener.local_addr().map_err(|e| live_error(addr, e))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| live_error(addr, e))?;
        Ok(Self {
            addr,
            shared: Arc::new(Shared {
                channels: Mutex::new(Vec::new()),
                clients: Mutex::new(Vec::new()),
                stop: AtomicBool::new(false),
            }),
            listener: Some(listener),
            accept: None,
            pace,
            started: None,
        })
    }

    /// The address it listens on (the port the system chose when asked for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Starts accepting clients, once every channel is declared.
    fn start(&mut self) {
        let Some(listener) = self.listener.take() else {
            return;
        };
        let shared = Arc::clone(&self.shared);
        self.accept = Some(std::thread::spawn(move || accept_loop(&listener, &shared)));
    }

    /// Sleeps until the wall clock has caught up with simulated time `t_ns` at the pace.
    fn pace_to(&mut self, t_ns: u64) {
        let Some(pace) = self.pace else {
            return;
        };
        let started = *self.started.get_or_insert_with(Instant::now);
        let due = Duration::from_secs_f64(t_ns as f64 * 1e-9 / pace);
        if let Some(wait) = due.checked_sub(started.elapsed()) {
            std::thread::sleep(wait);
        }
    }
}

fn live_error(addr: SocketAddr, e: std::io::Error) -> Error {
    Error::Io {
        path: format!("ws://{addr}").into(),
        source: e,
    }
}

impl FoxgloveSink for LiveServer {
    fn channel(&mut self, schema_name: &str, schema: &str, topic: &str) -> Result<u16, Error> {
        let mut channels = self
            .shared
            .channels
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let id = channels.len() as u16 + 1;
        channels.push(Channel {
            id,
            topic: topic.to_string(),
            schema_name: schema_name.to_string(),
            schema: schema.to_string(),
        });
        Ok(id)
    }

    fn message(&mut self, channel: u16, t_ns: u64, json: &[u8]) -> Result<(), Error> {
        self.start();
        self.pace_to(t_ns);
        let json = Arc::new(json.to_vec());
        let mut clients = self
            .shared
            .clients
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        clients.retain(|c| {
            let m = Outgoing::Message {
                channel,
                t_ns,
                json: Arc::clone(&json),
            };
            // A full queue drops this message for that client; a closed one drops it.
            !matches!(c.try_send(m), Err(TrySendError::Disconnected(_)))
        });
        Ok(())
    }

    fn finish(mut self) -> Result<(), Error> {
        self.shared.stop.store(true, Ordering::SeqCst);
        for c in self
            .shared
            .clients
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .drain(..)
        {
            let _ = c.try_send(Outgoing::Close);
        }
        if let Some(accept) = self.accept.take() {
            let _ = accept.join();
        }
        Ok(())
    }
}

fn accept_loop(listener: &TcpListener, shared: &Arc<Shared>) {
    let mut clients: Vec<JoinHandle<()>> = Vec::new();
    while !shared.stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                let (tx, rx) = mpsc::sync_channel(QUEUE);
                let channels = shared
                    .channels
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .clone();
                shared
                    .clients
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .push(tx);
                clients.push(std::thread::spawn(move || {
                    // A client that fails (a closed socket, a bad handshake) only ends
                    // its own thread.
                    let _ = serve(stream, &channels, &rx);
                }));
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                std::thread::sleep(Duration::from_millis(20));
            }
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    for c in clients {
        let _ = c.join();
    }
}

/// One client: the handshake, `serverInfo` and `advertise`, then its subscriptions and
/// the messages for them until the run ends or the client leaves.
fn serve(stream: TcpStream, channels: &[Channel], rx: &Receiver<Outgoing>) -> Result<(), String> {
    stream.set_nonblocking(false).map_err(|e| e.to_string())?;
    let callback = |request: &Request, mut response: Response| {
        let offered = request
            .headers()
            .get("Sec-WebSocket-Protocol")
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.split(',').any(|p| p.trim() == SUBPROTOCOL));
        if offered && let Ok(v) = SUBPROTOCOL.parse() {
            response.headers_mut().insert("Sec-WebSocket-Protocol", v);
        }
        Ok(response)
    };
    let mut ws = tungstenite::accept_hdr(stream, callback).map_err(|e| e.to_string())?;
    ws.get_ref()
        .set_read_timeout(Some(Duration::from_millis(5)))
        .map_err(|e| e.to_string())?;
    send_text(
        &mut ws,
        &json!({
            "op": "serverInfo",
            "name": "roboloop",
            "capabilities": [],
            "supportedEncodings": ["json"],
            "metadata": {},
        }),
    )?;
    let advertised: Vec<_> = channels
        .iter()
        .map(|c| {
            json!({
                "id": c.id,
                "topic": c.topic,
                "encoding": "json",
                "schemaName": c.schema_name,
                "schema": c.schema,
                "schemaEncoding": "jsonschema",
            })
        })
        .collect();
    send_text(&mut ws, &json!({"op": "advertise", "channels": advertised}))?;
    // channel id -> subscription id
    let mut subscriptions: Vec<(u16, u32)> = Vec::new();
    loop {
        match ws.read() {
            Ok(Message::Text(text)) => handle(&text, &mut subscriptions),
            Ok(Message::Close(_)) => return Ok(()),
            Ok(_) => {}
            Err(tungstenite::Error::Io(e))
                if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return Err(e.to_string()),
        }
        loop {
            match rx.try_recv() {
                Ok(Outgoing::Message {
                    channel,
                    t_ns,
                    json,
                }) => {
                    for &(_, sub) in subscriptions.iter().filter(|(c, _)| *c == channel) {
                        let mut frame = Vec::with_capacity(13 + json.len());
                        frame.push(0x01);
                        frame.extend_from_slice(&sub.to_le_bytes());
                        frame.extend_from_slice(&t_ns.to_le_bytes());
                        frame.extend_from_slice(&json);
                        ws.send(Message::binary(frame)).map_err(|e| e.to_string())?;
                    }
                }
                Ok(Outgoing::Close) | Err(mpsc::TryRecvError::Disconnected) => {
                    let _ = ws.close(None);
                    let _ = ws.flush();
                    return Ok(());
                }
                Err(mpsc::TryRecvError::Empty) => break,
            }
        }
    }
}

/// A client's `subscribe` / `unsubscribe`.
fn handle(text: &str, subscriptions: &mut Vec<(u16, u32)>) {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(text) else {
        return;
    };
    let list = |key: &str| v[key].as_array().cloned().unwrap_or_default();
    match v["op"].as_str() {
        Some("subscribe") => {
            for s in list("subscriptions") {
                if let (Some(id), Some(channel)) = (s["id"].as_u64(), s["channelId"].as_u64()) {
                    subscriptions.push((channel as u16, id as u32));
                }
            }
        }
        Some("unsubscribe") => {
            let gone: Vec<u64> = list("subscriptionIds")
                .iter()
                .filter_map(serde_json::Value::as_u64)
                .collect();
            subscriptions.retain(|(_, sub)| !gone.contains(&u64::from(*sub)));
        }
        _ => {}
    }
}

fn send_text(ws: &mut WebSocket<TcpStream>, v: &serde_json::Value) -> Result<(), String> {
    ws.send(Message::text(v.to_string()))
        .map_err(|e| e.to_string())
}
