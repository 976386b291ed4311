//! The console across machines: the robot's console answers a station's requests over zenoh,
//! and `console --robot` serves the same page on the station, forwarding its API there.
//!
//! The robot's console stays the one authority: it checks every path, launches every run and
//! talks to the run's processes; the station's server only carries the page's requests to it
//! and its answers back (`ferroclimb/console/api`, a zenoh query per request) and says it is
//! alive (`ferroclimb/console/station/heartbeat`, 20 Hz). On the robot, a POST from the station
//! passes the link's command gate (once, in order, fresh); when the station falls silent for
//! the limit, the robot's console stops the run (the safe state, latched until a reset) and
//! answers the station's commands, but its reset, with a refusal until it resets.

use std::{
    io::{BufReader, Write},
    net::{SocketAddr, TcpStream},
    path::PathBuf,
    sync::{
        Arc,
        atomic::{AtomicBool, AtomicU64, Ordering},
    },
    time::{Duration, Instant},
};

use ferroclimb_link::{
    keys::{CommandGate, unix_ns},
    session::{self, Endpoints},
};
use serde_json::{Value, json};
use zenoh::Wait;

/// The key of the robot console's API.
pub const API_KEY: &str = "ferroclimb/console/api";
/// The key of the station's heartbeat.
pub const STATION_BEAT_KEY: &str = "ferroclimb/console/station/heartbeat";
/// How long the station waits for the robot's answer.
const ANSWER: Duration = Duration::from_secs(5);

/// The robot's side of a remote console.
pub(crate) struct RobotSide {
    /// zenoh endpoints it listens on for stations.
    pub listen: Vec<String>,
    /// The `user:password` file of the stations allowed in.
    pub users: Option<PathBuf>,
    /// The station's silence that stops the run, ms.
    pub station_timeout_ms: u64,
    /// How old a station's command may arrive, ms.
    pub freshness_ms: u64,
}

/// `--station` endpoints are TCP, and beyond loopback only with `--station-users`, as a
/// scene's link.
pub(crate) fn check_station(endpoints: &[String], users: bool) -> Result<(), String> {
    for e in endpoints {
        let Some(addr) = e.strip_prefix("tcp/") else {
            return Err(format!("--station `{e}`: expected `tcp/<address>:<port>`"));
        };
        let loopback = addr.starts_with("127.") || addr.starts_with("[::1]") || addr.starts_with("localhost:");
        if !loopback && !users {
            return Err(format!(
                "--station `{e}` is beyond loopback without --station-users: anyone who reaches it could drive the robot"
            ));
        }
    }
    Ok(())
}

/// One HTTP/1.1 request to the console on loopback, as its own page makes it: (status, body).
fn local_http(page: SocketAddr, token: &str, method: &str, path: &str, body: &str) -> Result<(u16, String), String> {
    let s = TcpStream::connect_timeout(&page, Duration::from_secs(2)).map_err(|e| e.to_string())?;
    s.set_read_timeout(Some(Duration::from_secs(10)))
        .map_err(|e| e.to_string())?;
    let mut w = s.try_clone().map_err(|e| e.to_string())?;
    write!(
        w,
        "{method} {path} HTTP/1.1\r\nHost: {page}\r\nAuthorization: Bearer {token}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
    .map_err(|e| e.to_string())?;
    let (status, bytes) = crate::http::read_response(&mut BufReader::new(s), 16 << 20).map_err(|e| e.to_string())?;
    let status = status.ok_or("the console's answer is not HTTP")?;
    Ok((status, String::from_utf8_lossy(&bytes).into_owned()))
}

fn answer(status: u16, body: &str) -> Vec<u8> {
    json!({"status": status, "body": body}).to_string().into_bytes()
}

fn refusal(status: u16, message: &str) -> Vec<u8> {
    answer(status, &json!({"error": message}).to_string())
}

/// Starts the robot's side in a thread: it answers stations until `stop` is set.
pub(crate) fn serve_robot_side(
    side: RobotSide,
    page: SocketAddr,
    token: String,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<()>, String> {
    let session = session::open(&Endpoints {
        listen: side.listen.clone(),
        connect: Vec::new(),
        users: side.users.clone(),
        credentials: None,
    })
    .map_err(|e| e.to_string())?;
    let queries = session
        .declare_queryable(API_KEY)
        .wait()
        .map_err(|e| format!("zenoh: cannot serve the console's API: {e}"))?;
    let beats = session
        .declare_subscriber(STATION_BEAT_KEY)
        .with(zenoh::handlers::RingChannel::new(16))
        .wait()
        .map_err(|e| format!("zenoh: cannot watch the station: {e}"))?;
    tracing::info!(listen = ?side.listen, "the console answers stations over zenoh");
    std::thread::Builder::new()
        .name("console-station".into())
        .spawn(move || {
            let limit = Duration::from_millis(side.station_timeout_ms);
            let mut gate = CommandGate::new(side.freshness_ms);
            let mut heard: Option<Instant> = None;
            let mut held = false;
            while !stop.load(Ordering::Relaxed) {
                while let Ok(Some(_)) = beats.try_recv() {
                    heard = Some(Instant::now());
                }
                if let Some(t) = heard
                    && !held
                    && t.elapsed() > limit
                {
                    let ms = t.elapsed().as_millis();
                    // Stop the run: the safe state, latched until the station resets.
                    let why = json!({"why": format!("the operator station was silent for {ms} ms")}).to_string();
                    match local_http(page, &token, "POST", "/api/stop", &why) {
                        Ok((200, _)) => {
                            tracing::error!(
                                "no heartbeat from the operator station for {ms} ms (limit {} ms): the run is stopped and holds until the station resets",
                                side.station_timeout_ms
                            );
                            held = true;
                        }
                        // No run going: nothing to hold.
                        _ => heard = None,
                    }
                }
                let Ok(Some(query)) = queries.recv_timeout(Duration::from_millis(10)) else {
                    continue;
                };
                let request: Value = query
                    .payload()
                    .and_then(|p| serde_json::from_slice(&p.to_bytes()).ok())
                    .unwrap_or(Value::Null);
                let method = request["method"].as_str().unwrap_or("");
                let path = request["path"].as_str().unwrap_or("");
                let reply = if !matches!(method, "GET" | "POST") || !path.starts_with("/api/") {
                    refusal(400, "expected a GET or POST of /api/…")
                } else if method == "POST"
                    && let Err(e) = gate.admit(
                        request["session"].as_u64().unwrap_or(0),
                        request["seq"].as_u64().unwrap_or(0),
                        request["stamp_ns"].as_u64().unwrap_or(0),
                        unix_ns(),
                    )
                {
                    tracing::warn!(%path, "refused a station's command: {e}");
                    refusal(409, &format!("refused: {e}"))
                } else if held && method == "POST" && path != "/api/reset" {
                    refusal(
                        409,
                        "the robot holds its safe state since the station fell silent; reset it first",
                    )
                } else {
                    let body = request["body"].as_str().unwrap_or("");
                    match local_http(page, &token, method, path, body) {
                        Ok((status, text)) => {
                            if held && path == "/api/reset" && status == 200 {
                                tracing::info!("the station is back and reset the robot");
                                held = false;
                            }
                            answer(status, &text)
                        }
                        Err(e) => refusal(502, &format!("the robot's console did not answer: {e}")),
                    }
                };
                if let Err(e) = query.reply(API_KEY, reply).wait() {
                    tracing::warn!("cannot answer the station: {e}");
                }
            }
            let _ = session.close().wait();
        })
        .map_err(|e| e.to_string())
}

/// The station's side: the console's page on `bind`, its API forwarded to the robot.
pub(crate) struct StationSide {
    pub robot: Vec<String>,
    pub credentials: Option<PathBuf>,
    pub bind: SocketAddr,
    pub token: String,
    pub allow_origins: Vec<String>,
}

/// Serves the station's console until `stop` is set.
pub(crate) fn serve_station(side: StationSide, stop: Arc<AtomicBool>) -> Result<(), String> {
    let session = session::open(&Endpoints {
        listen: Vec::new(),
        connect: side.robot.clone(),
        users: None,
        credentials: side.credentials.clone(),
    })
    .map_err(|e| e.to_string())?;
    let beat = session
        .declare_publisher(STATION_BEAT_KEY)
        .congestion_control(zenoh::qos::CongestionControl::Drop)
        .express(true)
        .wait()
        .map_err(|e| format!("zenoh: {e}"))?;
    let beating = stop.clone();
    let heart = std::thread::spawn(move || {
        let mut k = 0u64;
        while !beating.load(Ordering::Relaxed) {
            let _ = beat.put(k.to_le_bytes().to_vec()).wait();
            k += 1;
            std::thread::sleep(ferroclimb_link::station::HEARTBEAT_PERIOD);
        }
    });
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    let session_id = u64::from_str_radix(&ferroclimb::ipc::node::nonce().map_err(|e| e.to_string())?, 16).unwrap_or(1);
    let seq = Arc::new(AtomicU64::new(0));
    let robot = side.robot.join(", ");
    let result = rt.block_on(async {
        let listener = tokio::net::TcpListener::bind(side.bind)
            .await
            .map_err(|e| format!("cannot serve the console on {}: {e}", side.bind))?;
        let addr = listener.local_addr().map_err(|e| e.to_string())?;
        let forward = {
            let session = session.clone();
            move |method: axum::http::Method, uri: axum::http::Uri, body: axum::body::Bytes| {
                let (session, seq) = (session.clone(), seq.clone());
                async move {
                    let request = json!({
                        "method": method.as_str(), "path": uri.path(),
                        "body": String::from_utf8_lossy(&body),
                        "seq": seq.fetch_add(1, Ordering::SeqCst) + 1, "stamp_ns": unix_ns(), "session": session_id,
                    });
                    forward(&session, request).await
                }
            }
        };
        let app = axum::Router::new()
            .route(
                "/",
                axum::routing::get(|| async { axum::response::Html(ferroclimb_console::PAGE) }),
            )
            .route("/api/{*rest}", axum::routing::any(forward));
        let app = ferroclimb_console::guarded(
            app,
            ferroclimb_console::guard::Guard::new(addr, &side.token, &side.allow_origins),
        );
        outln!("console on http://{addr}/?token={} (the robot at {robot})", side.token);
        let _ = std::io::stdout().flush();
        let stopping = stop.clone();
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                while !stopping.load(Ordering::Relaxed) {
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            })
            .await
            .map_err(|e| e.to_string())
    });
    stop.store(true, Ordering::SeqCst);
    let _ = heart.join();
    let _ = session.close().wait();
    result
}

/// One request to the robot's console and its answer, as an HTTP response.
async fn forward(session: &zenoh::Session, request: Value) -> axum::response::Response {
    use axum::{http::StatusCode, response::IntoResponse};
    let gone = |message: String| (StatusCode::BAD_GATEWAY, axum::Json(json!({"error": message}))).into_response();
    let replies = match session
        .get(API_KEY)
        .payload(request.to_string().into_bytes())
        .timeout(ANSWER)
        .await
    {
        Ok(r) => r,
        Err(e) => return gone(format!("cannot ask the robot: {e}")),
    };
    let Ok(reply) = replies.recv_async().await else {
        return gone(format!(
            "the robot's console did not answer within {} s",
            ANSWER.as_secs()
        ));
    };
    let Ok(sample) = reply.result() else {
        return gone("the robot's console answered with an error".into());
    };
    let v: Value = serde_json::from_slice(&sample.payload().to_bytes()).unwrap_or(Value::Null);
    let status = v["status"]
        .as_u64()
        .and_then(|s| StatusCode::from_u16(s as u16).ok())
        .unwrap_or(StatusCode::BAD_GATEWAY);
    let body = v["body"].as_str().unwrap_or("").to_string();
    (status, [(axum::http::header::CONTENT_TYPE, "application/json")], body).into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_station_endpoint_is_tcp_and_beyond_loopback_only_with_users() {
        assert!(check_station(&["tcp/127.0.0.1:7448".into()], false).is_ok());
        assert!(check_station(&["tcp/0.0.0.0:7448".into()], true).is_ok());
        let e = check_station(&["tcp/0.0.0.0:7448".into()], false).unwrap_err();
        assert!(e.contains("beyond loopback without --station-users"), "{e}");
        let e = check_station(&["udp/127.0.0.1:7448".into()], true).unwrap_err();
        assert!(e.contains("expected `tcp/<address>:<port>`"), "{e}");
    }
}
