//! Reading an HTTP/1.1 answer, for the CLI's own small clients of the console (the station
//! side's requests to the robot's console) and for tests that speak to it as its page does.

use std::io::{BufRead, Read};

/// Reads one HTTP/1.1 response from `r`: its status (`None` if the first line is not an
/// HTTP status line) and its body, read by its Content-Length (some servers keep the
/// connection open) or else to the end, at most `cap` bytes either way.
pub fn read_response(r: &mut impl BufRead, cap: usize) -> std::io::Result<(Option<u16>, Vec<u8>)> {
    let mut line = String::new();
    r.read_line(&mut line)?;
    let status = line.get(9..12).and_then(|c| c.parse().ok());
    let mut length = None;
    loop {
        line.clear();
        r.read_line(&mut line)?;
        // The blank line, or the end of the answer.
        let l = line.trim_end();
        if l.is_empty() {
            break;
        }
        if let Some((k, v)) = l.split_once(':')
            && k.eq_ignore_ascii_case("content-length")
        {
            length = v.trim().parse::<usize>().ok();
        }
    }
    let mut bytes = Vec::new();
    match length {
        Some(n) => {
            bytes.resize(n.min(cap), 0);
            r.read_exact(&mut bytes)?;
        }
        None => {
            r.take(cap as u64).read_to_end(&mut bytes)?;
        }
    }
    Ok((status, bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_body_is_read_by_its_length_or_to_the_end_and_a_non_http_answer_has_no_status() {
        let answer = b"HTTP/1.1 422 Unprocessable Entity\r\ncontent-length: 5\r\n\r\nhello and more";
        let (status, body) = read_response(&mut &answer[..], 1 << 20).unwrap();
        assert_eq!((status, body.as_slice()), (Some(422), &b"hello"[..]));
        let open = b"HTTP/1.1 200 OK\r\n\r\nto the end";
        assert_eq!(
            read_response(&mut &open[..], 6).unwrap(),
            (Some(200), b"to the".to_vec())
        );
        assert_eq!(read_response(&mut &b"SSH-2.0\r\n\r\n"[..], 10).unwrap().0, None);
    }
}
