//! Who the console answers: only its operator. Binding to loopback does not stop a page open in
//! the operator's own browser from sending requests to it (a form post from another origin, or
//! DNS rebinding that makes a foreign name resolve to 127.0.0.1), so every request is checked:
//!
//! - `Host` must be an address the console serves (`127.0.0.1:PORT`, `localhost:PORT`,
//!   `[::1]:PORT`, or the bound address): a rebound foreign name is refused;
//! - `Origin`, when the browser sends one, must be the console's own (`http://<host>`), or
//!   one the operator allowed (`--allow-origin`, e.g. Foxglove's web app);
//! - every `/api/*` request carries the console's token, a secret printed at start (as notebook
//!   servers do) or read from a file the operator names: `Authorization: Bearer <token>`, or
//!   `?token=<token>` for the WebSocket, which a browser cannot give headers;
//! - a request that changes anything is a `POST` with `Content-Type: application/json`, which
//!   a cross-origin page cannot send without a preflight the console never grants.

use std::net::SocketAddr;

use axum::{
    http::{HeaderMap, Method, StatusCode, Uri, header},
    response::{IntoResponse, Json, Response},
};
use serde_json::json;

/// What the console accepts requests from.
#[derive(Clone, Debug)]
pub struct Guard {
    token: String,
    hosts: Vec<String>,
    origins: Vec<String>,
    everywhere: bool,
}

impl Guard {
    /// A guard for a console serving on `addr` with `token`; `allow_origins` are origins the
    /// operator trusts besides the console's own.
    pub fn new(addr: SocketAddr, token: &str, allow_origins: &[String]) -> Self {
        let port = addr.port();
        let mut hosts = vec![
            format!("127.0.0.1:{port}"),
            format!("localhost:{port}"),
            format!("[::1]:{port}"),
            addr.to_string(),
        ];
        hosts.dedup();
        let mut origins: Vec<String> = hosts.iter().map(|h| format!("http://{h}")).collect();
        origins.extend(allow_origins.iter().map(|o| o.trim_end_matches('/').to_string()));
        Self {
            token: token.to_string(),
            hosts,
            origins,
            everywhere: false,
        }
    }

    /// The token is required on every path (the Foxglove server, whose only path is its
    /// WebSocket).
    pub fn everywhere(mut self) -> Self {
        self.everywhere = true;
        self
    }

    /// Checks one request; `Err` is the answer to give instead.
    pub fn check(&self, method: &Method, uri: &Uri, headers: &HeaderMap) -> Result<(), Response> {
        let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).unwrap_or("");
        if !self.hosts.iter().any(|h| h.eq_ignore_ascii_case(host)) {
            return Err(refuse(
                StatusCode::FORBIDDEN,
                format!(
                    "Host `{host}` is not this console's address; expected one of {}",
                    self.hosts.join(", ")
                ),
            ));
        }
        if let Some(origin) = headers.get(header::ORIGIN) {
            let origin = origin.to_str().unwrap_or("");
            if !self.origins.iter().any(|o| o.eq_ignore_ascii_case(origin)) {
                return Err(refuse(
                    StatusCode::FORBIDDEN,
                    format!("Origin `{origin}` may not use this console; only its own page (or --allow-origin) may"),
                ));
            }
        }
        let path = uri.path();
        let guarded = self.everywhere || path.starts_with("/api/");
        if guarded && !self.has_token(uri, headers) {
            return Err(refuse(
                StatusCode::UNAUTHORIZED,
                "missing or wrong token; use the address the console printed at start (…/?token=…)".into(),
            ));
        }
        if method == Method::POST {
            let json = headers
                .get(header::CONTENT_TYPE)
                .and_then(|c| c.to_str().ok())
                .is_some_and(|c| {
                    c.split(';')
                        .next()
                        .is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json"))
                });
            if !json {
                return Err(refuse(
                    StatusCode::UNSUPPORTED_MEDIA_TYPE,
                    "a command must be sent as application/json".into(),
                ));
            }
        }
        Ok(())
    }

    /// The token from `Authorization: Bearer …` or `?token=…`, compared in constant time.
    fn has_token(&self, uri: &Uri, headers: &HeaderMap) -> bool {
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|a| a.to_str().ok())
            .and_then(|a| a.strip_prefix("Bearer "));
        let query = uri
            .query()
            .and_then(|q| q.split('&').find_map(|kv| kv.strip_prefix("token=")));
        [bearer, query]
            .into_iter()
            .flatten()
            .any(|t| same(t.as_bytes(), self.token.as_bytes()))
    }
}

/// Equal bytes, in time that does not depend on where they differ.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |d, (x, y)| d | (x ^ y)) == 0
}

fn refuse(status: StatusCode, message: String) -> Response {
    tracing::warn!(%status, "console refused a request: {message}");
    (status, Json(json!({ "error": message }))).into_response()
}

/// A fresh token: 128 bits from the system's random source, as hex.
pub fn fresh_token() -> Result<String, String> {
    use std::io::Read;
    let mut bytes = [0u8; 16];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut bytes))
        .map_err(|e| format!("cannot read /dev/urandom for the console's token: {e}"))?;
    Ok(bytes.iter().map(|b| format!("{b:02x}")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn guard() -> Guard {
        Guard::new(
            "127.0.0.1:8080".parse().unwrap(),
            "s3cret",
            &["https://app.foxglove.dev".into()],
        )
    }

    fn headers(pairs: &[(header::HeaderName, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(k.clone(), HeaderValue::from_str(v).unwrap());
        }
        h
    }

    fn status(r: Result<(), Response>) -> Option<StatusCode> {
        r.err().map(|r| r.status())
    }

    #[test]
    fn only_the_operators_requests_pass() {
        let g = guard();
        let uri: Uri = "/api/start".parse().unwrap();
        let ok = headers(&[
            (header::HOST, "127.0.0.1:8080"),
            (header::ORIGIN, "http://127.0.0.1:8080"),
            (header::AUTHORIZATION, "Bearer s3cret"),
            (header::CONTENT_TYPE, "application/json"),
        ]);
        assert_eq!(status(g.check(&Method::POST, &uri, &ok)), None);
        let with = |k: header::HeaderName, v: &str| {
            let mut h = ok.clone();
            h.insert(k, HeaderValue::from_str(v).unwrap());
            status(g.check(&Method::POST, &uri, &h))
        };
        assert_eq!(with(header::HOST, "evil.example:8080"), Some(StatusCode::FORBIDDEN));
        assert_eq!(with(header::ORIGIN, "http://evil.example"), Some(StatusCode::FORBIDDEN));
        assert_eq!(
            with(header::AUTHORIZATION, "Bearer s3cres"),
            Some(StatusCode::UNAUTHORIZED)
        );
        assert_eq!(
            with(header::CONTENT_TYPE, "text/plain"),
            Some(StatusCode::UNSUPPORTED_MEDIA_TYPE)
        );
        assert_eq!(with(header::ORIGIN, "https://app.foxglove.dev"), None);
        // The page itself needs no token; the WebSocket takes it in the query.
        let page = headers(&[(header::HOST, "localhost:8080")]);
        assert_eq!(status(g.check(&Method::GET, &"/".parse().unwrap(), &page)), None);
        assert_eq!(
            status(g.check(&Method::GET, &"/api/live".parse().unwrap(), &page)),
            Some(StatusCode::UNAUTHORIZED)
        );
        assert_eq!(
            status(g.check(&Method::GET, &"/api/live?token=s3cret".parse().unwrap(), &page)),
            None
        );
    }

    #[test]
    fn tokens_are_fresh_and_compared_whole() {
        let (a, b) = (fresh_token().unwrap(), fresh_token().unwrap());
        assert_eq!(a.len(), 32);
        assert_ne!(a, b);
        assert!(same(b"abc", b"abc") && !same(b"abc", b"abd") && !same(b"abc", b"ab"));
    }
}
