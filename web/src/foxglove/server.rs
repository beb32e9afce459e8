//! The Foxglove WebSocket server: a [`Publisher`] (owned by the one task that decodes the
//! swarm's samples) advertises channels and publishes messages on a `broadcast`; [`serve`]
//! accepts clients, each with its own task that forwards what it subscribed to. A slow client
//! loses messages (and is told so in a warning status); nothing here ever waits for a client.

use std::collections::{BTreeMap, BTreeSet};
use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use futures_util::{SinkExt, StreamExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{broadcast, watch, Semaphore};
use tokio_tungstenite::tungstenite::handshake::server::{ErrorResponse, Request, Response};
use tokio_tungstenite::tungstenite::http::{HeaderValue, StatusCode};
use tokio_tungstenite::tungstenite::protocol::WebSocketConfig;
use tokio_tungstenite::tungstenite::{Bytes, Message};
use tokio_tungstenite::WebSocketStream;

use super::protocol::{self, ChannelSpec, ClientOp, Level, Subscriptions, SUBPROTOCOL};

/// Channels advertised at most (per-agent channels of the largest swarm, and a few shared).
pub const MAX_CHANNELS: usize = 4 * wire::bounds::MAX_AGENTS + 64;
/// Clients connected at once; beyond it a new connection is closed before the handshake.
pub const MAX_CLIENTS: usize = 32;
/// Messages kept for clients that fall behind before they start losing them: about a second
/// of a 100-agent swarm's decoded channels at 100 Hz.
pub const BROADCAST_CAPACITY: usize = 16_384;
/// How long a connection may take to complete the WebSocket handshake.
pub const HANDSHAKE_TIMEOUT: Duration = Duration::from_secs(10);

/// What the publisher hands every client task.
#[derive(Debug)]
pub enum LiveEvent {
    /// New channels (id, spec).
    Advertise(Vec<(u32, Arc<ChannelSpec>)>),
    /// One message: channel id, log time (ns since the Unix epoch), payload.
    Message { channel: u32, log_time_ns: u64, data: Bytes },
}

type ChannelList = Arc<Vec<(u32, Arc<ChannelSpec>)>>;

/// The clients' side: the channels so far and the stream of what follows.
#[derive(Debug, Clone)]
pub struct LiveHandle {
    channels: watch::Receiver<ChannelList>,
    events: broadcast::Sender<Arc<LiveEvent>>,
    session_id: String,
}

/// The publishing side, owned by one task.
#[derive(Debug)]
pub struct Publisher {
    by_topic: BTreeMap<String, u32>,
    channels: watch::Sender<ChannelList>,
    events: broadcast::Sender<Arc<LiveEvent>>,
    /// Channels refused because [`MAX_CHANNELS`] were already advertised.
    pub refused_channels: u64,
}

/// A publisher and the handle [`serve`] gives its clients.
#[must_use]
pub fn live() -> (Publisher, LiveHandle) {
    let (channels, channels_rx) = watch::channel(Arc::new(Vec::new()));
    let (events, _) = broadcast::channel(BROADCAST_CAPACITY);
    let session_id = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis()).to_string();
    let handle = LiveHandle { channels: channels_rx, events: events.clone(), session_id };
    (Publisher { by_topic: BTreeMap::new(), channels, events, refused_channels: 0 }, handle)
}

impl Publisher {
    /// The id of the channel with `spec`'s topic, advertising it to every client if it is
    /// new; `None` once [`MAX_CHANNELS`] are advertised. A topic keeps its first spec.
    pub fn channel(&mut self, spec: &ChannelSpec) -> Option<u32> {
        if let Some(id) = self.by_topic.get(&spec.topic) {
            return Some(*id);
        }
        if self.by_topic.len() >= MAX_CHANNELS {
            self.refused_channels += 1;
            return None;
        }
        let id = u32::try_from(self.by_topic.len()).ok()?;
        self.by_topic.insert(spec.topic.clone(), id);
        let spec = Arc::new(spec.clone());
        self.channels.send_modify(|list| Arc::make_mut(list).push((id, Arc::clone(&spec))));
        // No client connected is fine: the next one reads the list.
        let _ = self.events.send(Arc::new(LiveEvent::Advertise(vec![(id, spec)])));
        Some(id)
    }

    /// Publishes one message of channel `channel` to every client subscribed to it.
    pub fn publish(&self, channel: u32, log_time_ns: u64, data: Bytes) {
        if self.events.receiver_count() > 0 {
            let _ = self.events.send(Arc::new(LiveEvent::Message { channel, log_time_ns, data }));
        }
    }

    /// Clients connected now.
    #[must_use]
    pub fn clients(&self) -> usize {
        self.events.receiver_count()
    }
}

/// Accepts Foxglove clients on `listener` until `shutdown` resolves.
pub async fn serve(listener: TcpListener, live: LiveHandle, shutdown: impl Future<Output = ()>) {
    let slots = Arc::new(Semaphore::new(MAX_CLIENTS));
    tokio::pin!(shutdown);
    loop {
        let accepted = tokio::select! {
            () = &mut shutdown => break,
            accepted = listener.accept() => accepted,
        };
        let (stream, peer) = match accepted {
            Ok(a) => a,
            Err(e) => {
                // Out of descriptors or a reset before accept: the next one may work.
                tracing::warn!(error = %e, "foxglove: accept failed");
                tokio::time::sleep(Duration::from_millis(50)).await;
                continue;
            }
        };
        let Ok(slot) = Arc::clone(&slots).try_acquire_owned() else {
            tracing::warn!(%peer, "foxglove: {MAX_CLIENTS} clients connected, refusing another");
            continue;
        };
        let live = live.clone();
        tokio::spawn(async move {
            if let Err(e) = client(stream, live).await {
                tracing::info!(%peer, error = %e, "foxglove client ended");
            }
            drop(slot);
        });
    }
}

/// Selects [`SUBPROTOCOL`] if the client offers it; refuses the upgrade otherwise.
fn negotiate(request: &Request, mut response: Response) -> Result<Response, ErrorResponse> {
    let offered = request
        .headers()
        .get_all("sec-websocket-protocol")
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !offered {
        let mut refusal = ErrorResponse::new(Some(format!("offer the subprotocol {SUBPROTOCOL}")));
        *refusal.status_mut() = StatusCode::BAD_REQUEST;
        return Err(refusal);
    }
    response.headers_mut().insert("sec-websocket-protocol", HeaderValue::from_static(SUBPROTOCOL));
    Ok(response)
}

type Socket = WebSocketStream<TcpStream>;

async fn send_text(ws: &mut Socket, text: String) -> Result<(), tokio_tungstenite::tungstenite::Error> {
    ws.send(Message::Text(text.into())).await
}

/// One client: `serverInfo`, the channels so far, then what it subscribes to.
async fn client(stream: TcpStream, live: LiveHandle) -> Result<(), tokio_tungstenite::tungstenite::Error> {
    let config = WebSocketConfig::default()
        .max_message_size(Some(protocol::MAX_CLIENT_MESSAGE_BYTES))
        .max_frame_size(Some(protocol::MAX_CLIENT_MESSAGE_BYTES));
    let handshake = tokio_tungstenite::accept_hdr_async_with_config(stream, negotiate, Some(config));
    let Ok(ws) = tokio::time::timeout(HANDSHAKE_TIMEOUT, handshake).await else {
        return Ok(());
    };
    let mut ws = ws?;
    // Subscribe before reading the list: a channel advertised in between comes twice, and
    // the second is skipped; none is missed.
    let mut events = live.events.subscribe();
    let channels = live.channels.borrow().clone();
    let mut advertised: BTreeSet<u32> = channels.iter().map(|(id, _)| *id).collect();
    send_text(&mut ws, protocol::server_info("swarm web", &live.session_id)).await?;
    send_text(&mut ws, protocol::advertise(channels.iter().map(|(id, s)| (*id, &**s)))).await?;
    let mut subs = Subscriptions::default();
    loop {
        tokio::select! {
            event = events.recv() => match event {
                Ok(event) => match &*event {
                    LiveEvent::Advertise(list) => {
                        let new: Vec<_> = list.iter().filter(|(id, _)| advertised.insert(*id)).collect();
                        if !new.is_empty() {
                            send_text(&mut ws, protocol::advertise(new.iter().map(|(id, s)| (*id, &**s)))).await?;
                        }
                    }
                    LiveEvent::Message { channel, log_time_ns, data } => {
                        if let Some(sub) = subs.for_channel(*channel) {
                            let frame = protocol::message_data(sub, *log_time_ns, data);
                            ws.send(Message::Binary(frame.into())).await?;
                        }
                    }
                },
                Err(broadcast::error::RecvError::Lagged(n)) => {
                    let text = format!("this client is too slow: {n} messages dropped");
                    send_text(&mut ws, protocol::status(Level::Warning, &text)).await?;
                }
                Err(broadcast::error::RecvError::Closed) => break,
            },
            incoming = ws.next() => match incoming {
                None | Some(Ok(Message::Close(_))) => break,
                Some(Err(e)) => return Err(e),
                Some(Ok(Message::Text(text))) => {
                    let refusals = match protocol::parse_client(&text) {
                        Ok(ClientOp::Subscribe(list)) => subs.subscribe(&list, |c| advertised.contains(&c)),
                        Ok(ClientOp::Unsubscribe(ids)) => {
                            subs.unsubscribe(&ids);
                            Vec::new()
                        }
                        Ok(ClientOp::Unsupported(op)) => vec![format!("{op}: not supported by this server")],
                        Err(e) => vec![e.to_string()],
                    };
                    for r in refusals {
                        send_text(&mut ws, protocol::status(Level::Warning, &r)).await?;
                    }
                }
                Some(Ok(Message::Binary(_))) => {
                    send_text(&mut ws, protocol::status(Level::Warning, "client publishing is not supported")).await?;
                }
                // Pings are answered by tungstenite itself.
                Some(Ok(_)) => {}
            },
        }
    }
    Ok(())
}
