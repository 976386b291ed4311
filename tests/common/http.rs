//! HTTP/1.1 requests as the console's page makes them, for the tests of the console and its
//! peers (the CLI's, and a user's crate's).

#![allow(dead_code)]

use std::{
    io::{BufReader, Write},
    net::TcpStream,
};

use serde_json::Value;

/// One HTTP/1.1 request; (status, JSON body, or the body as a JSON string if it is not
/// JSON). Reads the body by its Content-Length: some servers keep the connection open.
pub fn http(addr: &str, method: &str, path: &str, body: &str) -> (u16, Value) {
    http_with(addr, method, path, body, &[])
}

/// [`http`] with extra headers; a `Host` or `Content-Type` among them replaces the default.
pub fn http_with(addr: &str, method: &str, path: &str, body: &str, extra: &[(&str, &str)]) -> (u16, Value) {
    try_http_with(addr, method, path, body, extra).unwrap_or_else(|e| panic!("{method} http://{addr}{path}: {e}"))
}

/// [`http_with`], giving the connection's error back: for a server that may drop a
/// connection it has just accepted (chromedriver, still starting on a loaded machine).
pub fn try_http_with(
    addr: &str,
    method: &str,
    path: &str,
    body: &str,
    extra: &[(&str, &str)],
) -> std::io::Result<(u16, Value)> {
    let s = TcpStream::connect(addr)?;
    s.set_read_timeout(Some(std::time::Duration::from_secs(60)))?;
    let mut w = s.try_clone()?;
    let given = |name: &str| extra.iter().any(|(k, _)| k.eq_ignore_ascii_case(name));
    let mut head = format!("{method} {path} HTTP/1.1\r\n");
    if !given("host") {
        head += &format!("Host: {addr}\r\n");
    }
    if !given("content-type") {
        head += "Content-Type: application/json\r\n";
    }
    for (k, v) in extra {
        head += &format!("{k}: {v}\r\n");
    }
    write!(
        w,
        "{head}Content-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )?;
    let (status, bytes) = ferroclimb_cli::http::read_response(&mut BufReader::new(s), usize::MAX)?;
    let status = status.unwrap_or(0);
    let text = String::from_utf8_lossy(&bytes).into_owned();
    Ok((status, serde_json::from_str(&text).unwrap_or(Value::String(text))))
}

/// One API request to the console page at `page` with its `token`, as the page makes it.
pub fn api(page: &str, token: &str, method: &str, path: &str, body: &str) -> (u16, Value) {
    http_with(
        page,
        method,
        path,
        body,
        &[("Authorization", &format!("Bearer {token}"))],
    )
}
