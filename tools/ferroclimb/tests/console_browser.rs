//! End to end in headless Chromium (Debian's chromium and chromium-driver, driven over
//! WebDriver): the page refuses a speed above the robot's limit, then sets a 700 mm path at
//! 700 mm/min, starts a simulated run, sees the robot move and finish; on a weld, it shows the
//! weld's controls, the arc, the phase and the seam the camera found. With
//! `FERROCLIMB_SCREENSHOT=<file.png>` it saves a screenshot of the page mid-run.

mod common;

use std::{
    process::{Child, Command, Stdio},
    time::{Duration, Instant},
};

use common::{console, http};
use serde_json::{Value, json};

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

struct Driver {
    child: Child,
    addr: String,
    session: String,
    /// The browser's profile, removed after it (with `open`).
    profile: Option<common::Scratch>,
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = http(&self.addr, "DELETE", &format!("/session/{}", self.session), "");
        let _ = self.child.kill();
        let _ = self.child.wait();
        self.profile = None;
    }
}

impl Driver {
    fn start(profile: &std::path::Path) -> Self {
        assert!(
            std::path::Path::new(CHROMIUM).exists() && std::path::Path::new(CHROMEDRIVER).exists(),
            "this test needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver; .ci/run does)"
        );
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        std::fs::create_dir_all(profile).unwrap();
        // Its log beside the profile, which a failing test keeps.
        let child = Command::new(CHROMEDRIVER)
            .arg(format!("--port={port}"))
            .arg(format!("--log-path={}", profile.join("chromedriver.log").display()))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start chromedriver");
        let addr = format!("127.0.0.1:{port}");
        let t0 = Instant::now();
        while std::net::TcpStream::connect(&addr).is_err() {
            assert!(t0.elapsed() < Duration::from_secs(10), "chromedriver did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        let args = [
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1560,1000",
        ]
        .map(String::from)
        .into_iter()
        .chain([format!("--user-data-dir={}", profile.display())])
        .collect::<Vec<_>>();
        let caps = json!({"capabilities": {"alwaysMatch": {"browserName": "chrome",
            "goog:chromeOptions": {"binary": CHROMIUM, "args": args}}}});
        // Listening is not yet serving: on a loaded machine chromedriver has reset the first
        // connection it accepted. Retry a dropped connection, for a bounded time.
        let (status, v) = loop {
            match common::try_http_with(&addr, "POST", "/session", &caps.to_string(), &[]) {
                Ok(answer) => break answer,
                Err(e) => {
                    assert!(t0.elapsed() < Duration::from_secs(60), "chromedriver: {e}");
                    std::thread::sleep(Duration::from_millis(200));
                }
            }
        };
        assert_eq!(status, 200, "{v}");
        let session = v["value"]["sessionId"].as_str().unwrap().to_string();
        Self {
            child,
            addr,
            session,
            profile: None,
        }
    }

    /// A browser on the console's page as the operator opens it: the address the console
    /// printed, with its token (a fresh profile under `label`).
    fn open(c: &common::Console, label: &str) -> Self {
        let profile = common::temp(label);
        let mut d = Self::start(&profile);
        d.profile = Some(profile);
        d.call(
            "POST",
            "/url",
            json!({"url": format!("http://{}/?token={}", c.page, c.token)}),
        );
        d
    }

    fn call(&self, method: &str, path: &str, body: Value) -> Value {
        let (status, v) = http(
            &self.addr,
            method,
            &format!("/session/{}{path}", self.session),
            &if body.is_null() {
                String::new()
            } else {
                body.to_string()
            },
        );
        assert_eq!(status, 200, "{method} {path}: {v}");
        v["value"].clone()
    }

    fn element(&self, css: &str) -> String {
        let v = self.call("POST", "/element", json!({"using": "css selector", "value": css}));
        v.as_object()
            .and_then(|o| o.values().next())
            .and_then(Value::as_str)
            .unwrap()
            .to_string()
    }

    fn type_into(&self, css: &str, text: &str) {
        let e = self.element(css);
        self.call("POST", &format!("/element/{e}/clear"), json!({}));
        self.call("POST", &format!("/element/{e}/value"), json!({"text": text}));
    }

    fn click(&self, css: &str) {
        let e = self.element(css);
        self.call("POST", &format!("/element/{e}/click"), json!({}));
    }

    /// A click `(dx, dy)` CSS pixels from the element's centre, as a mouse event on it.
    fn click_at(&self, id: &str, dx: i64, dy: i64) {
        self.script(&format!(
            "const e = document.getElementById('{id}'), r = e.getBoundingClientRect();
             e.dispatchEvent(new MouseEvent('click', {{bubbles: true,
                 clientX: r.left + r.width / 2 + {dx}, clientY: r.top + r.height / 2 + {dy}}}));"
        ));
    }

    fn script(&self, js: &str) -> Value {
        self.call("POST", "/execute/sync", json!({"script": js, "args": []}))
    }

    fn text(&self, css: &str) -> String {
        let e = self.element(css);
        self.call("GET", &format!("/element/{e}/text"), Value::Null)
            .as_str()
            .unwrap_or_default()
            .to_string()
    }
}

fn wait(what: &str, secs: u64, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(t0.elapsed() < Duration::from_secs(secs), "{what} within {secs} s");
        std::thread::sleep(Duration::from_millis(200));
    }
}

#[test]
#[ignore = "needs Debian's chromium and chromium-driver; .ci/run installs them and runs it"]
fn the_page_sets_a_200_mm_path_starts_a_run_and_sees_the_robot_move_and_finish() {
    let c = console("console-browser");
    let d = Driver::open(&c, "chromium-profile");
    wait("the page loads the scene", 10, || d.text("#scene") == "scene console");

    // Drawing: a click ahead and to the right of a 100 mm line's end adds a right turn to it.
    d.type_into("#path", "L 100");
    d.click("#check");
    wait("the preview", 5, || d.text("#message").starts_with("path of 100 mm"));
    d.click("#draw");
    d.click_at("wall", 100, -150);
    let value = || {
        d.script("return document.getElementById('path').value")
            .as_str()
            .unwrap_or_default()
            .to_string()
    };
    wait("a drawn piece", 5, || value().starts_with("L 100, A "));
    let drawn = value();
    let degrees: f64 = drawn.rsplit(' ').next().unwrap().parse().unwrap();
    assert!(degrees < 0.0 && degrees > -180.0, "a right turn: {drawn}");
    wait("the drawn path checked", 5, || {
        d.text("#message").starts_with("path of ")
    });
    d.click("#draw");

    // Refused on the server, said on the page, nothing started.
    // 200 mm at 700 mm/min: the run is real time, 17 s of it (700 mm took a minute of CI).
    d.type_into("#path", "L 200");
    d.type_into("#speed", "2500");
    d.click("#start");
    wait("the refusal", 5, || {
        d.text("#message").contains("at most the robot's 1800 mm/min")
    });
    assert_eq!(d.text("#run-state"), "idle");

    d.type_into("#speed", "700");
    d.click("#start");
    wait("the run starts", 10, || d.text("#run-state") == "running");
    let y = || {
        d.script("return window.ferroclimb.live.pose[1]")
            .as_f64()
            .unwrap_or(0.0)
    };
    // The first state of the run, then where the robot starts.
    wait("the first state", 20, || {
        d.script("return window.ferroclimb.live.states").as_u64().unwrap_or(0) > 0
    });
    let y0 = y();
    assert!(
        (y0 - 1.0).abs() < 0.01,
        "the robot starts at the console scene's start: {y0}"
    );
    wait("the robot moves", 20, || y() > y0 + 0.05);
    if let Ok(path) = std::env::var("FERROCLIMB_SCREENSHOT") {
        wait("half the path", 60, || y() > y0 + 0.1);
        let png = d.call("GET", "/screenshot", Value::Null);
        std::fs::write(&path, decode_base64(png.as_str().unwrap())).unwrap();
    }
    wait("the run finishes", 120, || d.text("#run-state") == "finished");
    let end = y();
    assert!(
        (end - (y0 + 0.2)).abs() < 0.02,
        "the robot ends 200 mm up the wall: {y0} → {end}"
    );
    assert!(d.text("#clock").contains("the run finished"));
}

/// The page on a weld (the console's weld shortened, in lockstep): it becomes the weld's, refuses
/// a travel speed above the robot's, starts the weld and shows the arc on, the phase, the torch
/// and the camera's findings drawn. With `FERROCLIMB_WELD_SCREENSHOT=<file.png>` it saves a
/// screenshot while the arc burns.
#[test]
#[ignore = "needs Debian's chromium and chromium-driver; .ci/run installs them and runs it"]
fn the_page_runs_a_weld_and_shows_the_arc_the_phase_and_the_seam_found() {
    let c = common::console_of(
        "console-browser-weld",
        "scenes/console_weld.ron",
        &[
            ("clock: WallClock", "clock: Lockstep"),
            ("duration: 240.0", "duration: 9.0"),
        ],
    );
    let d = Driver::open(&c, "chromium-profile-weld");
    wait("the page loads the scene", 10, || {
        d.text("#scene") == "scene console_weld"
    });
    assert_eq!(d.text("#job-title").to_lowercase(), "weld");
    wait("the seam checked", 5, || {
        d.text("#message").starts_with("weld of 1700 mm along seam butt")
    });
    let shown = |css: &str| {
        d.script(&format!(
            // Laid out: no ancestor is hidden.
            "return document.querySelector('{css}').offsetParent !== null"
        ))
        .as_bool()
        .unwrap()
    };
    assert!(
        !shown("#path") && shown("#weld-phase"),
        "the weld's controls, not the path's"
    );
    d.type_into("#speed", "2500");
    d.click("#start");
    wait("the refusal", 5, || {
        d.text("#message").contains("at most the robot's 1800 mm/min")
    });
    assert_eq!(d.text("#run-state"), "idle");
    d.type_into("#speed", "600");
    d.click("#start");
    wait("the arc strikes", 240, || d.text("#weld-arc") == "ON");
    assert_eq!(d.text("#weld-phase"), "welding");
    let count = |js: &str| d.script(js).as_u64().unwrap_or(0);
    wait("the camera's findings", 30, || {
        count("return window.ferroclimb.live.weld.found.length") > 20
    });
    if let Ok(path) = std::env::var("FERROCLIMB_WELD_SCREENSHOT") {
        wait("a second and a half of arc", 60, || {
            count("return window.ferroclimb.live.weld.trail_on_seam.filter((p) => p[2]).length") > 30
        });
        let png = d.call("GET", "/screenshot", Value::Null);
        std::fs::write(&path, decode_base64(png.as_str().unwrap())).unwrap();
    }
    wait("the run finishes", 240, || d.text("#run-state") == "finished");
    let error = d.text("#weld-error");
    let lateral: f64 = error.split(',').next().unwrap().trim().parse().unwrap();
    assert!(lateral.abs() < 1.0, "the lateral error estimate at the end: {error} mm");
    assert!(d.text("#clock").contains("the run finished"));
}

/// Standard base64 (the screenshot), without a dependency.
fn decode_base64(s: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let bytes: Vec<u8> = s
        .bytes()
        .filter(|c| *c != b'=' && !c.is_ascii_whitespace())
        .map(value)
        .collect();
    bytes
        .chunks(4)
        .flat_map(|q| {
            let n = q
                .iter()
                .enumerate()
                .fold(0u32, |n, (i, v)| n | u32::from(*v) << (18 - 6 * i));
            let out = [(n >> 16) as u8, (n >> 8) as u8, n as u8];
            out.into_iter().take(q.len().saturating_sub(1))
        })
        .collect()
}
