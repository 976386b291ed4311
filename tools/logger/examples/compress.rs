//! What chunk compression would cost and save on a log: rewrites `LOG.mcap` message by message
//! with the logger's chunk size, without compression (the baseline, in the same process) and
//! with LZ4 and zstd, `--rounds N` times each, and prints the size and the writer's time per
//! round (median, p90, max) and their ratios to the baseline.
//!
//! `cargo run --release -p ferroclimb-logger --features compression --example compress -- LOG.mcap [--rounds N]`
//!
//! Not built by default: the compressors are C libraries (zstd-sys, lz4-sys), and every reader
//! of a compressed log (`replay`, `log info`, the fuzz campaign) would need them too.

use std::{io::Cursor, time::Instant};

fn rewrite(bytes: &[u8], compression: Option<mcap::Compression>) -> (usize, f64) {
    let started = Instant::now();
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(Some(64 * 1024))
        .create(Cursor::new(Vec::new()))
        .expect("writer");
    for m in mcap::MessageStream::new(bytes).expect("a log") {
        w.write(&m.expect("a message")).expect("write");
    }
    w.finish().expect("finish");
    let seconds = started.elapsed().as_secs_f64();
    (w.into_inner().into_inner().len(), seconds)
}

fn stats(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.9), v[v.len() - 1])
}

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("usage: compress LOG.mcap [--rounds N]");
    let rounds: usize = match (args.next().as_deref(), args.next()) {
        (Some("--rounds"), Some(n)) => n.parse().expect("--rounds N"),
        _ => 5,
    };
    let bytes = std::fs::read(&path).expect("read the log");
    let mb = bytes.len() as f64 / 1e6;
    println!("{path}: {:.2} MB, {rounds} rounds each", mb);
    println!(
        "| compression | size | × smaller | write median | p90 | max | × the baseline's time | CPU per MB of log |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let cases = [
        ("none", None),
        ("lz4", Some(mcap::Compression::Lz4)),
        ("zstd", Some(mcap::Compression::Zstd)),
    ];
    let mut baseline: Option<(usize, f64)> = None;
    for (name, c) in cases {
        let runs: Vec<(usize, f64)> = (0..rounds).map(|_| rewrite(&bytes, c)).collect();
        let size = runs[0].0;
        let (median, p90, max) = stats(runs.iter().map(|r| r.1).collect());
        let (base_size, base_time) = *baseline.get_or_insert((size, median));
        println!(
            "| {name} | {:.2} MB | {:.2} | {:.1} ms | {:.1} ms | {:.1} ms | {:.2} | {:.2} ms |",
            size as f64 / 1e6,
            base_size as f64 / size as f64,
            median * 1e3,
            p90 * 1e3,
            max * 1e3,
            median / base_time,
            median * 1e3 / mb
        );
    }
}
