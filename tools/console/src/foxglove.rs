//! Live data for Foxglove through its WebSocket protocol (`foxglove.websocket.v1`): the
//! server announces itself, advertises one JSON channel per topic with its JSON schema, and
//! sends each subscribed message as a binary frame: opcode 1, subscription id (u32 LE),
//! time stamp (u64 LE, ns), JSON payload.

use std::{collections::BTreeMap, sync::Arc};

use axum::{
    Router,
    extract::{
        State,
        ws::{Message, WebSocket, WebSocketUpgrade},
    },
    http::{HeaderMap, StatusCode, header},
    response::{IntoResponse, Response},
    routing::get,
};
use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio::sync::broadcast;

use crate::live::Forwarded;

/// The subprotocol Foxglove asks for.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";

/// The channels: (id, topic, schema name, JSON schema).
fn channels() -> Vec<(u32, String, &'static str, String)> {
    let wanted = ["state", "command", "telemetry", "status"];
    ferroclimb_ipc::json::schemas()
        .into_iter()
        .filter(|(_, topic, _)| wanted.contains(topic))
        .enumerate()
        .map(|(i, (name, topic, schema))| {
            (
                i as u32 + 1,
                format!("/{topic}"),
                name,
                String::from_utf8_lossy(&schema).into_owned(),
            )
        })
        .collect()
}

/// The Foxglove endpoint: a WebSocket at `/`.
pub fn router(messages: broadcast::Sender<Arc<Forwarded>>) -> Router {
    Router::new().route("/", get(upgrade)).with_state(messages)
}

async fn upgrade(
    ws: WebSocketUpgrade,
    headers: HeaderMap,
    State(messages): State<broadcast::Sender<Arc<Forwarded>>>,
) -> Response {
    // A client that does not speak the protocol is refused rather than sent frames it will
    // misread.
    let asked = headers
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .any(|p| p.trim() == SUBPROTOCOL);
    if !asked {
        return (
            StatusCode::BAD_REQUEST,
            format!("expected the WebSocket subprotocol {SUBPROTOCOL}"),
        )
            .into_response();
    }
    ws.protocols([SUBPROTOCOL])
        .on_upgrade(move |socket| session(socket, messages.subscribe()))
}

async fn session(socket: WebSocket, mut messages: broadcast::Receiver<Arc<Forwarded>>) {
    let (mut tx, mut rx) = socket.split();
    let channels = channels();
    let info = json!({"op": "serverInfo", "name": "ferroclimb console", "capabilities": [],
                      "supportedEncodings": [], "metadata": {}, "sessionId": format!("{}", std::process::id())});
    let advertise = json!({"op": "advertise", "channels": channels.iter().map(|(id, topic, name, schema)| json!({
        "id": id, "topic": topic, "encoding": "json", "schemaName": name, "schema": schema,
        "schemaEncoding": "jsonschema"})).collect::<Vec<_>>()});
    for m in [info, advertise] {
        if tx.send(Message::Text(m.to_string().into())).await.is_err() {
            return;
        }
    }
    let by_topic: BTreeMap<String, u32> = channels.iter().map(|(id, t, _, _)| (t.clone(), *id)).collect();
    // channel id → subscription ids.
    let mut subscriptions: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    loop {
        tokio::select! {
            incoming = rx.next() => {
                let Some(Ok(msg)) = incoming else { return };
                let Message::Text(text) = msg else { continue };
                let Ok(v) = serde_json::from_str::<Value>(&text) else { continue };
                match v["op"].as_str() {
                    Some("subscribe") => {
                        for s in v["subscriptions"].as_array().into_iter().flatten() {
                            if let (Some(id), Some(ch)) = (s["id"].as_u64(), s["channelId"].as_u64()) {
                                subscriptions.entry(ch as u32).or_default().push(id as u32);
                            }
                        }
                    }
                    Some("unsubscribe") => {
                        let gone: Vec<u64> = v["subscriptionIds"].as_array().into_iter().flatten().filter_map(Value::as_u64).collect();
                        for subs in subscriptions.values_mut() {
                            subs.retain(|s| !gone.contains(&u64::from(*s)));
                        }
                    }
                    _ => {}
                }
            }
            forwarded = messages.recv() => {
                let m = match forwarded {
                    Ok(m) => m,
                    // A slow client skips what it missed.
                    Err(broadcast::error::RecvError::Lagged(_)) => continue,
                    Err(broadcast::error::RecvError::Closed) => return,
                };
                let (topic, stamp, payload) = &*m;
                let Some(channel) = by_topic.get(*topic) else { continue };
                for sub in subscriptions.get(channel).into_iter().flatten() {
                    let mut frame = Vec::with_capacity(13 + payload.len());
                    frame.push(1u8);
                    frame.extend(sub.to_le_bytes());
                    frame.extend(stamp.to_le_bytes());
                    frame.extend(payload.as_bytes());
                    if tx.send(Message::Binary(frame.into())).await.is_err() {
                        return;
                    }
                }
            }
        }
    }
}
