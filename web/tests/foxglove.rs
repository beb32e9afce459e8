//! The Foxglove WebSocket server against a client speaking the protocol (tokio-tungstenite):
//! the handshake selects `foxglove.websocket.v1`, the client gets `serverInfo` and the
//! channels, subscribes, and receives binary `messageData` with its subscription id.
// A failed unwrap is a failed test; `allow-unwrap-in-tests` does not reach helper functions.
#![allow(clippy::unwrap_used)]

use std::net::SocketAddr;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;
use web::foxglove::{self, ChannelSpec, Publisher};

const T: Duration = Duration::from_secs(10);

type Client = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

fn spec(topic: &str) -> ChannelSpec {
    ChannelSpec {
        topic: topic.into(),
        encoding: "json".into(),
        schema_name: "swarm.Test".into(),
        schema: r#"{"type":"object"}"#.into(),
        schema_encoding: Some("jsonschema".into()),
    }
}

async fn server() -> (Publisher, SocketAddr) {
    let (publisher, handle) = foxglove::live();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(foxglove::serve(listener, handle, std::future::pending()));
    (publisher, addr)
}

async fn connect(addr: SocketAddr) -> Client {
    let mut request = format!("ws://{addr}/").into_client_request().unwrap();
    request.headers_mut().insert("sec-websocket-protocol", foxglove::SUBPROTOCOL.parse().unwrap());
    let (ws, response) =
        tokio::time::timeout(T, tokio_tungstenite::connect_async(request)).await.unwrap().unwrap();
    assert_eq!(
        response.headers().get("sec-websocket-protocol").and_then(|v| v.to_str().ok()),
        Some(foxglove::SUBPROTOCOL)
    );
    ws
}

async fn next(ws: &mut Client) -> Message {
    tokio::time::timeout(T, ws.next()).await.expect("a message in time").unwrap().unwrap()
}

async fn next_json(ws: &mut Client) -> Value {
    match next(ws).await {
        Message::Text(t) => serde_json::from_str(&t).unwrap(),
        other => panic!("expected a text message, got {other:?}"),
    }
}

#[tokio::test]
async fn a_client_gets_the_channels_subscribes_and_receives_message_data() {
    let (mut publisher, addr) = server().await;
    let tf = publisher.channel(&spec("/tf")).unwrap();
    let mut ws = connect(addr).await;
    let info = next_json(&mut ws).await;
    assert_eq!(info["op"], "serverInfo", "{info}");
    assert!(info["capabilities"].is_array() && info["sessionId"].is_string(), "{info}");
    let advertised = next_json(&mut ws).await;
    assert_eq!(advertised["op"], "advertise");
    assert_eq!(advertised["channels"][0]["topic"], "/tf");
    assert_eq!(advertised["channels"][0]["id"], tf);
    assert_eq!(advertised["channels"][0]["schemaName"], "swarm.Test");

    // A channel that appears while connected is advertised to the client.
    let agent = publisher.channel(&spec("/agent/1")).unwrap();
    assert_eq!(publisher.channel(&spec("/tf")), Some(tf), "a topic keeps its channel");
    let later = next_json(&mut ws).await;
    assert_eq!(
        (later["op"].as_str(), later["channels"][0]["id"].as_u64()),
        (Some("advertise"), Some(agent.into()))
    );

    // Subscribe to both plus an unknown channel: the warning about the unknown one says the
    // subscribe was handled.
    let subscribe = json!({"op": "subscribe", "subscriptions": [
        {"id": 7, "channelId": tf}, {"id": 8, "channelId": agent}, {"id": 9, "channelId": 999}]});
    ws.send(Message::Text(subscribe.to_string().into())).await.unwrap();
    let warning = next_json(&mut ws).await;
    assert_eq!((warning["op"].as_str(), warning["level"].as_u64()), (Some("status"), Some(1)), "{warning}");

    publisher.publish(agent, 1_700_000_000_000_000_123, br#"{"x":1}"#.to_vec().into());
    publisher.publish(tf, 42, br#"{"y":2}"#.to_vec().into());
    for (sub, time, payload) in
        [(8u32, 1_700_000_000_000_000_123u64, &br#"{"x":1}"#[..]), (7, 42, br#"{"y":2}"#)]
    {
        let Message::Binary(data) = next(&mut ws).await else { panic!("expected messageData") };
        assert_eq!(data[0], 1, "opcode messageData");
        assert_eq!(u32::from_le_bytes(data[1..5].try_into().unwrap()), sub);
        assert_eq!(u64::from_le_bytes(data[5..13].try_into().unwrap()), time);
        assert_eq!(&data[13..], payload);
    }

    // Unsubscribed, the channel's messages stop; the other one's still come.
    let unsubscribe = json!({"op": "unsubscribe", "subscriptionIds": [8]});
    ws.send(Message::Text(unsubscribe.to_string().into())).await.unwrap();
    let probe = json!({"op": "getParameters", "parameterNames": []});
    ws.send(Message::Text(probe.to_string().into())).await.unwrap();
    assert_eq!(
        next_json(&mut ws).await["op"],
        "status",
        "unsupported ops are answered, after the unsubscribe"
    );
    publisher.publish(agent, 1, b"{}".to_vec().into());
    publisher.publish(tf, 2, b"{}".to_vec().into());
    let Message::Binary(data) = next(&mut ws).await else { panic!("expected messageData") };
    assert_eq!(u32::from_le_bytes(data[1..5].try_into().unwrap()), 7, "only the subscribed channel");
}

#[tokio::test]
async fn a_client_without_the_subprotocol_is_refused() {
    let (_publisher, addr) = server().await;
    let request = format!("ws://{addr}/").into_client_request().unwrap();
    let refused = tokio::time::timeout(T, tokio_tungstenite::connect_async(request)).await.unwrap();
    match refused {
        Err(tokio_tungstenite::tungstenite::Error::Http(response)) => assert_eq!(response.status(), 400),
        other => panic!("expected an HTTP refusal, got {other:?}"),
    }
}
