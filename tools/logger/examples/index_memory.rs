//! What an MCAP writer keeps in memory as it writes: resident memory of this process after
//! a tenth of `N` messages and after all of them, written to a file in the temp directory
//! through `mcap::Writer` with the logger's settings but for the chunk size, on 15 channels
//! (the logger's with a view) of `BYTES`-byte messages. The writer keeps one chunk index per
//! chunk for the file's summary, so the growth is per chunk, not per message.
//!
//! `cargo run --release -p ferroclimb-logger --example index_memory -- [N] [CHUNK_BYTES] [BYTES]`
//! (defaults: 543 602 messages, what a 3-minute soak of `paper_platform_wallclock.ron` logs;
//! 65 536; 530, that soak's mean message).

use std::{collections::BTreeMap, fs::File, io::BufWriter};

fn resident_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

fn main() {
    let arg = |i: usize, default: u64| std::env::args().nth(i).and_then(|a| a.parse().ok()).unwrap_or(default);
    let (n, chunk, bytes) = (arg(1, 543_602), arg(2, 64 * 1024), arg(3, 530));
    let path = std::env::temp_dir().join(format!("ferroclimb-index-memory-{}.mcap", std::process::id()));
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(chunk))
        .create(BufWriter::new(File::create(&path).expect("a temp file")))
        .expect("a writer");
    let channels: Vec<u16> = (0..15)
        .map(|i| {
            let schema = w.add_schema(&format!("s{i}"), "jsonschema", b"{}").expect("a schema");
            w.add_channel(schema, &format!("t{i}"), "json", &BTreeMap::new())
                .expect("a channel")
        })
        .collect();
    let payload = vec![b'x'; bytes as usize];
    let mut at_tenth = 0;
    for k in 0..n {
        let header = mcap::records::MessageHeader {
            channel_id: channels[(k % 15) as usize],
            sequence: k as u32,
            log_time: k * 1000,
            publish_time: k * 1000,
        };
        w.write_to_known_channel(&header, &payload).expect("a write");
        if k == n / 10 {
            at_tenth = resident_kib();
        }
    }
    let at_end = resident_kib();
    w.finish().expect("the summary");
    let size = std::fs::metadata(&path).map_or(0, |m| m.len());
    let _ = std::fs::remove_file(&path);
    let chunks = (size as f64 * 0.9 / chunk as f64).max(1.0);
    println!(
        "{n} messages of {bytes} B in {chunk}-byte chunks ({size} B written): resident {at_tenth} KiB after a tenth, {at_end} KiB at the end; {:+} KiB, about {:.0} B per chunk",
        at_end as i64 - at_tenth as i64,
        (at_end as f64 - at_tenth as f64) * 1024.0 / chunks
    );
}
