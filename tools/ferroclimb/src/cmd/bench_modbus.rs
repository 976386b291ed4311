//! `ferroclimb bench-modbus`: the hardware adapter's Modbus TCP I/O over loopback against the
//! emulated drive set in the same process. Prints medians and percentiles of a raw
//! tokio-modbus round trip (the baseline), of one tick's I/O for every unit over one shared
//! connection and over one connection per unit, their ratios, and the highest control rate
//! each holds (the rates tried in turn, 1 s each, at most 0.1 % of ticks late).

use std::{
    path::Path,
    time::{Duration, Instant},
};

use ferroclimb::{
    hardware::Adapter,
    scene::schema::hardware::{Connections, Hardware, ModbusLink},
};
use ferroclimb_emulator::Emulator;

/// Runs the benchmark for the scene's drive set.
pub fn run(path: &Path, rounds: u64) -> Result<(), String> {
    let loaded = crate::registry().load(path).map_err(|e| e.to_string())?;
    let (drives, robot, _, framing) = ferroclimb_emulator::from_scene(&loaded.scene)?;
    let Some(hw) = loaded.scene.backend.get::<Hardware>() else {
        return Err("not a hardware scene".into());
    };
    let emulator =
        Emulator::start(&drives, robot, "127.0.0.1:0".parse().expect("address"), framing).map_err(|e| e.to_string())?;
    let addr = emulator.addr();
    let units = drives.wheels.len() + drives.legs.len() + 1;
    outln!(
        "Modbus TCP over loopback, emulated drive set in this process: {units} units ({} wheel drives, {} leg actuators, a localiser); {rounds} rounds each",
        drives.wheels.len(),
        drives.legs.len()
    );

    let raw = raw_round_trips(addr, drives.wheels[0].unit, rounds)?;
    outln!("{:<52} {}", "raw tokio-modbus, read 1 register of 1 unit", stats(&raw));

    let mut medians = Vec::new();
    let mut rates = Vec::new();
    for connections in [Connections::Shared, Connections::PerUnit] {
        let mut hw = hw.clone();
        hw.link = ModbusLink::Tcp {
            address: addr.to_string(),
            connections,
        };
        let mut adapter = Adapter::open(&hw, false)?;
        let transactions = 2 * (adapter.devices() - 1) + 1;
        let tick = |a: &mut Adapter| -> Result<(), String> {
            let faults = a.exchange_once() + a.write_zero();
            if faults > 0 {
                return Err(format!("{faults} drive fault(s) during the benchmark"));
            }
            Ok(())
        };
        for _ in 0..200 {
            tick(&mut adapter)?;
        }
        let mut times = Vec::with_capacity(rounds as usize);
        for _ in 0..rounds {
            let t0 = Instant::now();
            tick(&mut adapter)?;
            times.push(t0.elapsed().as_nanos() as u64);
        }
        let label = format!("tick I/O, {connections:?} connection(s), {transactions} transactions");
        outln!("{label:<52} {}", stats(&times));
        medians.push(median(&times));
        // The highest rate held: ticks paced at the rate, late if their I/O ends after the
        // next tick is due.
        let mut held = None;
        for hz in [250u32, 500, 1000, 2000, 4000, 8000] {
            let period = Duration::from_secs_f64(1.0 / f64::from(hz));
            let n = hz as u64;
            let t0 = Instant::now();
            let mut late = 0u64;
            for k in 0..n {
                let due = t0 + period * k as u32;
                let now = Instant::now();
                if now < due {
                    std::thread::sleep(due - now);
                }
                tick(&mut adapter)?;
                if Instant::now() > due + period {
                    late += 1;
                }
            }
            let ok = late * 1000 <= n;
            outln!(
                "  {hz:>5} Hz: {late} of {n} ticks late{}",
                if ok { "" } else { "  (not held)" }
            );
            if !ok {
                break;
            }
            held = Some(hz);
        }
        rates.push(held);
    }
    let raw_median = median(&raw);
    outln!(
        "ratio of medians: shared tick / raw round trip {:.1}× (19 transactions), per-unit tick / shared tick {:.2}×",
        medians[0] / raw_median,
        medians[1] / medians[0]
    );
    let show = |r: Option<u32>| r.map_or("none of the rates tried".into(), |hz| format!("{hz} Hz"));
    outln!(
        "highest rate held for all {units} units: shared {}, per unit {}",
        show(rates[0]),
        show(rates[1])
    );
    Ok(())
}

/// One FC4 read of one register, `rounds` times, with tokio-modbus alone.
fn raw_round_trips(addr: std::net::SocketAddr, unit: u8, rounds: u64) -> Result<Vec<u64>, String> {
    use tokio_modbus::{client::Reader, prelude::SlaveContext};
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(|e| e.to_string())?;
    rt.block_on(async {
        let stream = tokio::net::TcpStream::connect(addr).await.map_err(|e| e.to_string())?;
        stream.set_nodelay(true).map_err(|e| e.to_string())?;
        let mut ctx = tokio_modbus::client::tcp::attach(stream);
        ctx.set_slave(tokio_modbus::Slave(unit));
        let mut times = Vec::with_capacity(rounds as usize);
        for i in 0..rounds + 200 {
            let t0 = Instant::now();
            ctx.read_input_registers(1, 1)
                .await
                .map_err(|e| e.to_string())?
                .map_err(|e| format!("{e:?}"))?;
            if i >= 200 {
                times.push(t0.elapsed().as_nanos() as u64);
            }
        }
        Ok(times)
    })
}

fn median(ns: &[u64]) -> f64 {
    let mut v = ns.to_vec();
    v.sort_unstable();
    v[v.len() / 2] as f64
}

fn stats(ns: &[u64]) -> String {
    let mut ns = ns.to_vec();
    ns.sort_unstable();
    let q = |p: f64| ns[((ns.len() - 1) as f64 * p).round() as usize] as f64 / 1e3;
    format!(
        "median {:>8.1} µs  p99 {:>8.1}  p99.9 {:>8.1}  max {:>8.1}",
        q(0.5),
        q(0.99),
        q(0.999),
        q(1.0)
    )
}
