//! `ferroclimb console`: the server's API (every command checked before anything reaches a
//! run), a run started, paused, stopped, reset and finished through it, and Foxglove's
//! WebSocket protocol beside it.

mod common;

use std::time::{Duration, Instant};

use common::{Console, console, http_with};
use serde_json::{Value, json};

fn live(c: &Console) -> Value {
    c.api("GET", "/api/live", "").1
}

/// Polls the live view until `done` holds (or panics after `secs`).
fn wait_for(c: &Console, secs: u64, what: &str, done: impl Fn(&Value) -> bool) -> Value {
    let t0 = Instant::now();
    loop {
        let v = live(c);
        if done(&v) {
            return v;
        }
        assert!(t0.elapsed() < Duration::from_secs(secs), "{what}: {v:#}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn bad_commands_are_refused_with_a_message_and_nothing_starts() {
    let c = console("console-refuse");
    let refused = |path: &str, body: &str| {
        let (status, v) = c.api("POST", path, body);
        (status, v["error"].as_str().unwrap_or_default().to_string())
    };
    let cases = [
        (
            r#"{"path": "L 700", "speed_mm_min": 2500}"#,
            "speed 2500 mm/min: expected more than 0 and at most the robot's 1800 mm/min",
        ),
        (
            r#"{"path": "L 700", "speed_mm_min": -1}"#,
            "speed -1 mm/min: expected more than 0 and at most the robot's 1800 mm/min",
        ),
        (
            r#"{"path": "L 700, B 3", "speed_mm_min": 700}"#,
            "piece 2 `B 3`: expected `L <length mm>` or `A <radius mm> <degrees>`",
        ),
        (
            r#"{"path": "A 200 400", "speed_mm_min": 700}"#,
            "piece 1 `A 200 400`: angle 400°; expected a non-zero angle within ±360°",
        ),
        (
            r#"{"speed_mm_min": 700}"#,
            "the request has no `path` text (e.g. \"L 700\")",
        ),
    ];
    for (body, message) in cases {
        for endpoint in ["/api/path", "/api/start"] {
            assert_eq!(refused(endpoint, body), (422, message.to_string()), "{endpoint} {body}");
        }
    }
    let (status, message) = refused("/api/start", "{not json");
    assert_eq!(status, 422);
    assert!(message.starts_with("the request is not JSON: "), "{message}");
    for endpoint in ["/api/pause", "/api/resume", "/api/stop"] {
        assert_eq!(
            refused(endpoint, ""),
            (409, "no run is going; start one first".to_string())
        );
    }
    assert_eq!(
        refused("/api/reset", ""),
        (409, "no run is going; nothing to reset".to_string())
    );
    assert_eq!(live(&c)["run"]["state"], "idle", "nothing was launched");
    let (status, preview) = c.api(
        "POST",
        "/api/path",
        r#"{"path": "L 400, A 200 -90, L 485.84", "speed_mm_min": "700"}"#,
    );
    assert_eq!(status, 200);
    assert!(
        (preview["length_mm"].as_f64().unwrap() - 1200.0).abs() < 0.01,
        "{preview}"
    );
    let length = preview["length_mm"].as_f64().unwrap();
    assert!((preview["duration_s"].as_f64().unwrap() - length / 700.0 * 60.0).abs() < 1e-6);
    let page = c.api("GET", "/", "").1;
    assert!(page.as_str().unwrap().contains("ferroclimb console"));
}

#[test]
fn a_run_is_started_paused_stopped_reset_and_finishes() {
    let c = console("console-run");
    let (status, started) = c.api("POST", "/api/start", r#"{"path": "L 120", "speed_mm_min": 1800}"#);
    assert_eq!(status, 200, "{started}");
    // 120 mm at 30 mm/s: 4 s, plus 2 s to settle.
    assert_eq!(started["duration_s"], json!(6.0));
    let v = wait_for(&c, 20, "the robot moves", |v| {
        v["live"]["pose"][1].as_f64().unwrap_or(0.0) > 1.02
    });
    assert_eq!(v["run"]["state"], "running");
    assert_eq!(c.api("POST", "/api/pause", "").0, 200);
    let paused = wait_for(&c, 5, "paused", |v| v["live"]["paused"] == json!(true));
    let at = paused["live"]["path_time"].as_f64().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        live(&c)["live"]["path_time"].as_f64().unwrap(),
        at,
        "the path stands still"
    );
    assert_eq!(c.api("POST", "/api/resume", "").0, 200);
    wait_for(&c, 5, "resumed", |v| v["live"]["path_time"].as_f64().unwrap() > at);
    assert_eq!(c.api("POST", "/api/stop", "").0, 200);
    let held = wait_for(&c, 5, "stopped", |v| {
        v["live"]["processes"]["ctrl"]["mode"] == "safe hold"
    });
    assert_eq!(
        held["live"]["processes"]["ctrl"]["fault"],
        "stopped by the operator (console)"
    );
    assert_eq!(c.api("POST", "/api/reset", "").0, 200);
    wait_for(&c, 5, "reset", |v| v["live"]["processes"]["ctrl"]["mode"] == "running");
    let end = wait_for(&c, 30, "finished", |v| v["run"]["state"] != "running");
    assert_eq!(end["run"]["state"], "finished", "{end:#}");
    let y = end["live"]["pose"][1].as_f64().unwrap();
    assert!(y > 1.05, "the robot went along the path: y = {y}");
    assert!(end["run"]["metrics"]["controllers"]["operator"].is_object(), "{end:#}");
    // The run's log has the telemetry and the operator's commands too.
    let mcap = c.out.join("run1/out/operator.mcap");
    let info = common::ferroclimb(&["log", "info", mcap.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&info.stdout);
    assert!(info.status.success(), "{text}");
    for topic in ["telemetry", "operator"] {
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with(topic))
            .unwrap_or_else(|| panic!("{text}"));
        assert!(!line.contains(" 0 messages"), "{line}");
    }
}

/// A console with a run started on a 300 mm line, and a runtime for its WebSocket clients.
fn started_run(label: &str) -> (Console, tokio::runtime::Runtime) {
    let c = console(label);
    let (status, _) = c.api("POST", "/api/start", r#"{"path": "L 300", "speed_mm_min": 1800}"#);
    assert_eq!(status, 200);
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    (c, rt)
}

/// The operator's Foxglove client request: the printed address with its token, Foxglove's
/// subprotocol.
fn foxglove_request(c: &Console) -> tokio_tungstenite::tungstenite::handshake::client::Request {
    use tokio_tungstenite::tungstenite::{client::IntoClientRequest, http::HeaderValue};
    let mut r = format!("ws://{}/?token={}", c.foxglove, c.token)
        .into_client_request()
        .unwrap();
    r.headers_mut().insert(
        "Sec-WebSocket-Protocol",
        HeaderValue::from_static("foxglove.websocket.v1"),
    );
    r
}

#[test]
fn foxglove_clients_get_the_channels_and_the_live_state() {
    use tokio_tungstenite::tungstenite::Message;
    let (c, rt) = started_run("console-foxglove");
    rt.block_on(async {
        use futures_util::{SinkExt, StreamExt};
        let request = || foxglove_request(&c);
        let (mut ws, response) = tokio_tungstenite::connect_async(request()).await.unwrap();
        assert_eq!(
            response.headers().get("sec-websocket-protocol").unwrap(),
            "foxglove.websocket.v1"
        );
        let text = |m: Message| serde_json::from_str::<Value>(m.to_text().unwrap()).unwrap();
        let info = text(ws.next().await.unwrap().unwrap());
        assert_eq!(info["op"], "serverInfo");
        let advertise = text(ws.next().await.unwrap().unwrap());
        assert_eq!(advertise["op"], "advertise");
        let state = advertise["channels"]
            .as_array()
            .unwrap()
            .iter()
            .find(|ch| ch["topic"] == "/state")
            .expect("a /state channel")
            .clone();
        assert_eq!(state["encoding"], "json");
        assert_eq!(state["schemaEncoding"], "jsonschema");
        let sub = json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": state["id"]}]});
        ws.send(Message::Text(sub.to_string().into())).await.unwrap();
        let frame = tokio::time::timeout(Duration::from_secs(20), async {
            loop {
                if let Some(Ok(Message::Binary(b))) = ws.next().await {
                    return b;
                }
            }
        })
        .await
        .expect("a message within 20 s");
        assert_eq!(frame[0], 1, "opcode messageData");
        assert_eq!(
            u32::from_le_bytes(frame[1..5].try_into().unwrap()),
            7,
            "subscription id"
        );
        let payload: Value = serde_json::from_slice(&frame[13..]).unwrap();
        assert!(payload["pose"].is_array(), "{payload}");
        let stamp = u64::from_le_bytes(frame[5..13].try_into().unwrap());
        assert_eq!(json!(stamp), payload["stamp_ns"]);

        // A second client that floods the server with garbage is told why and closed; the
        // first goes on receiving its frames.
        let (mut flood, _) = tokio_tungstenite::connect_async(request()).await.unwrap();
        for _ in 0..200 {
            if flood.send(Message::Text("{not json".into())).await.is_err() {
                break;
            }
        }
        let ended = tokio::time::timeout(Duration::from_secs(10), async {
            let mut refused = 0;
            while let Some(m) = flood.next().await {
                match m {
                    Ok(Message::Text(t)) => {
                        let v: Value = serde_json::from_str(&t).unwrap();
                        if v["op"] == "status" && v["level"] == 2 {
                            refused += 1;
                        }
                    }
                    Ok(Message::Close(_)) | Err(_) => break,
                    _ => {}
                }
            }
            refused
        })
        .await;
        let refused = ended.expect("the flooder is closed within 10 s");
        assert!(refused >= 1, "the flooder was told why: {refused} refusals");
        let more = tokio::time::timeout(Duration::from_secs(10), async {
            loop {
                if let Some(Ok(Message::Binary(b))) = ws.next().await {
                    return b;
                }
            }
        })
        .await;
        assert!(more.is_ok(), "the first client still gets frames");
    });
}

#[test]
fn foxglove_clients_see_the_run_in_3d_in_foxglove_schemas() {
    use tokio_tungstenite::tungstenite::Message;
    let (c, rt) = started_run("console-foxglove-3d");
    rt.block_on(async {
        use futures_util::{SinkExt, StreamExt};
        let r = foxglove_request(&c);
        let (mut ws, _) = tokio_tungstenite::connect_async(r).await.unwrap();
        let text = |m: Message| serde_json::from_str::<Value>(m.to_text().unwrap()).unwrap();
        let _info = text(ws.next().await.unwrap().unwrap());
        let advertise = text(ws.next().await.unwrap().unwrap());
        // Subscription id → (topic, schema name, schema) for Foxglove's own channels.
        let mut wanted = std::collections::BTreeMap::new();
        let mut subscriptions = Vec::new();
        for ch in advertise["channels"].as_array().unwrap() {
            let name = ch["schemaName"].as_str().unwrap();
            if name.starts_with("foxglove.") {
                let id = 100 + wanted.len() as u64;
                let schema: Value = serde_json::from_str(ch["schema"].as_str().unwrap()).unwrap();
                wanted.insert(
                    id,
                    (ch["topic"].as_str().unwrap().to_string(), name.to_string(), schema),
                );
                subscriptions.push(json!({"id": id, "channelId": ch["id"]}));
            }
        }
        let topics: Vec<&str> = wanted.values().map(|(t, _, _)| t.as_str()).collect();
        for t in ["/tf", "/tf_static", "/scene", "/pose", "/reference", "/joints", "/log"] {
            assert!(topics.contains(&t), "{t} advertised: {topics:?}");
        }
        let sub = json!({"op": "subscribe", "subscriptions": subscriptions});
        ws.send(Message::Text(sub.to_string().into())).await.unwrap();
        // Until each of the moving and the once-a-second channels has sent one that validates.
        let mut seen = std::collections::BTreeSet::new();
        tokio::time::timeout(Duration::from_secs(30), async {
            while !["/tf", "/tf_static", "/scene", "/pose", "/reference"]
                .iter()
                .all(|t| seen.contains(*t))
            {
                let Some(Ok(Message::Binary(b))) = ws.next().await else {
                    continue;
                };
                let id = u64::from(u32::from_le_bytes(b[1..5].try_into().unwrap()));
                let (topic, name, schema) = &wanted[&id];
                let payload: Value = serde_json::from_slice(&b[13..]).unwrap();
                ferroclimb_frames::check::validate(schema, &payload)
                    .unwrap_or_else(|e| panic!("{topic} ({name}): {e}\n{payload}"));
                seen.insert(topic.clone());
            }
        })
        .await
        .unwrap_or_else(|_| panic!("within 30 s, only {seen:?}"));
    });
}

#[test]
fn a_scene_without_a_platform_or_weld_controller_is_refused() {
    let o = common::ferroclimb(&["console", "scenes/paper_arm.ron", "--port", "0", "--no-foxglove"]);
    assert!(!o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        "error: scenes/paper_arm.ron: the console needs a scene with a platform or a weld controller"
    );
}

/// The console's weld, shortened to its run-in, the strike and a few seconds of welding, in
/// lockstep (a debug build does not keep the wall clock with the rapier arm and the camera):
/// the operator sets the travel speed, sees the seam, the torch with its arc and the camera's
/// findings, and a pause puts the arc out until the platform moves again.
#[test]
fn a_weld_is_started_from_the_console_which_shows_the_seam_the_torch_and_the_arc() {
    let c = common::console_of(
        "console-weld",
        "scenes/console_weld.ron",
        &[
            ("clock: WallClock", "clock: Lockstep"),
            ("duration: 240.0", "duration: 9.0"),
        ],
    );
    let scene = c.api("GET", "/api/scene", "").1;
    assert_eq!(scene["job"], "weld", "{scene}");
    let seam = &scene["weld"]["points"];
    assert!(seam.as_array().unwrap().len() > 100, "the drawn seam: {seam}");
    assert_eq!(seam[0], json!([1.0, 0.3]));
    // The speed is checked as a path's; a weld needs no path.
    let (status, v) = c.api("POST", "/api/start", r#"{"speed_mm_min": 2500}"#);
    assert_eq!(
        (status, v["error"].as_str().unwrap_or_default()),
        (
            422,
            "travel speed 2500 mm/min: expected more than 0 and at most the robot's 1800 mm/min"
        )
    );
    let (status, preview) = c.api("POST", "/api/path", r#"{"speed_mm_min": 300}"#);
    assert_eq!(status, 200, "{preview}");
    assert_eq!(preview["duration_s"], json!(18.0), "half the speed, twice the time");
    assert_eq!(live(&c)["run"]["state"], "idle", "nothing was launched");
    let (status, started) = c.api("POST", "/api/start", r#"{"speed_mm_min": 600}"#);
    assert_eq!(status, 200, "{started}");
    assert_eq!(started["duration_s"], json!(9.0));
    let welding = wait_for(&c, 300, "the arc strikes", |v| v["live"]["weld"]["arc"] == json!(true));
    assert_eq!(welding["live"]["weld"]["phase"], "welding");
    assert_eq!(c.api("POST", "/api/pause", "").0, 200);
    let paused = wait_for(&c, 60, "the weld pauses", |v| v["live"]["weld"]["phase"] == "paused");
    assert_eq!(
        paused["live"]["weld"]["arc"],
        json!(false),
        "the arc is out while the platform stands"
    );
    assert_eq!(c.api("POST", "/api/resume", "").0, 200);
    wait_for(&c, 60, "the weld goes on", |v| v["live"]["weld"]["phase"] != "paused");
    let end = wait_for(&c, 300, "finished", |v| v["run"]["state"] != "running");
    assert_eq!(end["run"]["state"], "finished", "{end:#}");
    let w = &end["live"]["weld"];
    // The torch's path: on the seam (drawn at x = 1 m, the real joint within 3 mm of it) where
    // the arc burnt.
    let trail = w["trail"].as_array().unwrap();
    let burning: Vec<&Value> = trail.iter().filter(|p| p[2] == json!(1.0)).collect();
    assert!(
        burning.len() > 20,
        "{} of {} trail points with the arc on",
        burning.len(),
        trail.len()
    );
    for p in &burning {
        let x = p[0].as_f64().unwrap();
        assert!((x - 1.0).abs() < 0.004, "the torch at x = {x} with the arc on");
    }
    // And against the drawn line, for the close view: within the fit-up's 3 mm wander. The arc
    // strikes once the tip is within the weld's tolerance (0.5 mm) of the seam's start, so a
    // tip a fraction of a millimetre short of it may burn (on the wall clock: −0.04 mm seen).
    let on_seam = w["trail_on_seam"].as_array().unwrap();
    assert!(on_seam.len() == trail.len(), "{} of {}", on_seam.len(), trail.len());
    for p in on_seam.iter().filter(|p| p[2] == json!(1.0)) {
        let (s, lateral) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
        assert!((-0.0005..0.2).contains(&s) && lateral.abs() < 0.004, "{p:?}");
    }
    // The camera's findings, on the seam too.
    let found = w["found"].as_array().unwrap();
    assert!(found.len() > 50, "{} findings", found.len());
    assert!(
        found.iter().all(|p| (p[0].as_f64().unwrap() - 1.0).abs() < 0.004),
        "{found:?}"
    );
    // The torch's errors as the controller estimates them, small at the end (welding again).
    let errors = w["errors"].as_array().unwrap();
    let last = errors.last().expect("errors");
    assert!(
        last[1].as_f64().unwrap().abs() < 0.001 && last[2].as_f64().unwrap().abs() < 0.001,
        "{last:?}"
    );
    assert!(
        end["run"]["metrics"]["weld"]["weld"]["arc_seconds"].as_f64().unwrap() > 1.0,
        "{end:#}"
    );
}

#[test]
fn a_console_on_a_port_in_use_says_which_and_why() {
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port().to_string();
    let o = common::ferroclimb(&["console", "--port", &port, "--no-foxglove"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("error: cannot serve the console on 127.0.0.1:{port}: ")) && err.contains("in use"),
        "{err}"
    );
}

#[test]
fn the_console_obeys_only_its_operator() {
    let c = console("console-guard");
    let start = r#"{"path": "L 60", "speed_mm_min": 1800}"#;
    let bearer = format!("Bearer {}", c.token);
    let refused = |extra: &[(&str, &str)]| {
        let (status, v) = http_with(&c.page, "POST", "/api/start", start, extra);
        (status, v["error"].as_str().unwrap_or_default().to_string())
    };
    // A page from another origin, with the token even: refused (before, a text/plain POST
    // with `Origin: http://evil.example` started a run).
    let (status, e) = refused(&[("Authorization", &bearer), ("Origin", "http://evil.example")]);
    assert_eq!(status, 403, "{e}");
    assert!(
        e.contains("Origin `http://evil.example` may not use this console"),
        "{e}"
    );
    // A text/plain form post (what a cross-origin page can send without asking).
    let (status, e) = refused(&[("Authorization", &bearer), ("Content-Type", "text/plain")]);
    assert_eq!(
        (status, e.as_str()),
        (415, "a command must be sent as application/json")
    );
    // No token, a wrong one.
    for extra in [
        &[][..],
        &[("Authorization", "Bearer 0123456789abcdef0123456789abcdef")][..],
    ] {
        let (status, e) = refused(extra);
        assert_eq!(status, 401, "{e}");
        assert!(e.starts_with("missing or wrong token"), "{e}");
    }
    // A foreign Host (DNS rebinding) may not read the live view either.
    let (status, v) = http_with(
        &c.page,
        "GET",
        "/api/live",
        "",
        &[("Authorization", &bearer), ("Host", "evil.example:8080")],
    );
    assert_eq!(status, 403, "{v}");
    // Nothing was started by any of them.
    assert_eq!(live(&c)["run"]["state"], "idle");
    // The Foxglove WebSocket: no token, another origin, or no subprotocol are refused.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        use tokio_tungstenite::tungstenite::{client::IntoClientRequest, http::HeaderValue};
        let attempt = |url: String, origin: Option<&'static str>, protocol: bool| async move {
            let mut request = url.into_client_request().unwrap();
            if protocol {
                request.headers_mut().insert(
                    "Sec-WebSocket-Protocol",
                    HeaderValue::from_static("foxglove.websocket.v1"),
                );
            }
            if let Some(o) = origin {
                request.headers_mut().insert("Origin", HeaderValue::from_static(o));
            }
            tokio_tungstenite::connect_async(request).await.map(|_| ())
        };
        let with_token = format!("ws://{}/?token={}", c.foxglove, c.token);
        assert!(
            attempt(with_token.clone(), None, true).await.is_ok(),
            "the operator's client connects"
        );
        assert!(
            attempt(format!("ws://{}/", c.foxglove), None, true).await.is_err(),
            "no token"
        );
        assert!(
            attempt(with_token.clone(), Some("http://evil.example"), true)
                .await
                .is_err(),
            "a foreign origin"
        );
        assert!(attempt(with_token, None, false).await.is_err(), "no subprotocol");
    });
}

#[test]
fn a_token_file_too_short_to_be_a_secret_is_refused() {
    let dir = common::temp("console-token");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("token");
    std::fs::write(&file, "short\n").unwrap();
    let o = common::ferroclimb(&[
        "console",
        "--port",
        "0",
        "--no-foxglove",
        "--token-file",
        file.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stderr).trim(),
        format!(
            "error: the token in {} is 5 characters; expected at least 16 printable ones",
            file.display()
        )
    );
}
