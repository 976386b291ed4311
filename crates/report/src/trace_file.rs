//! A finished run as a file, so a controller process can hand it to the launcher, which writes
//! the same outputs as a single-process run. Little-endian f64s: exact, and read back bit for
//! bit.

use std::path::Path;

use ferroclimb_core::{ArmSample, CrossingSample, PlatformSample, WeldSample};

use crate::run::{FinishedRun, RunFault, RunKind};

/// Version 7: the weld's placement error, the detector's own (across, range) and the path's
/// lane moves, the readings the map refused, the chassis's estimated stance and its true one.
const MAGIC: &[u8; 8] = b"FCTRACE8";

fn platform_values(s: &PlatformSample) -> [f64; 18] {
    let mut v = [0.0; 18];
    v[0] = s.t;
    v[1..4].copy_from_slice(&s.pose);
    v[4..7].copy_from_slice(&s.pose_d);
    v[7..10].copy_from_slice(&s.error);
    v[10..12].copy_from_slice(&s.s);
    v[12..14].copy_from_slice(&s.twist);
    v[14..16].copy_from_slice(&s.twist_d);
    v[16] = s.d_hat;
    v
}

fn platform_sample(v: &[f64]) -> PlatformSample {
    let a2 = |i: usize| [v[i], v[i + 1]];
    let a3 = |i: usize| [v[i], v[i + 1], v[i + 2]];
    PlatformSample {
        t: v[0],
        pose: a3(1),
        pose_d: a3(4),
        error: a3(7),
        s: a2(10),
        twist: a2(12),
        twist_d: a2(14),
        d_hat: v[16],
    }
}

fn arm_values(s: &ArmSample) -> [f64; 18] {
    let mut v = [0.0; 18];
    v[0] = s.t;
    for (i, pair) in [s.q, s.q_d, s.dq, s.e, s.de, s.s, s.v_d, s.tau].iter().enumerate() {
        v[1 + 2 * i..3 + 2 * i].copy_from_slice(pair);
    }
    v
}

fn arm_sample(v: &[f64]) -> ArmSample {
    let a2 = |i: usize| [v[1 + 2 * i], v[2 + 2 * i]];
    ArmSample {
        t: v[0],
        q: a2(0),
        q_d: a2(1),
        dq: a2(2),
        e: a2(3),
        de: a2(4),
        s: a2(5),
        v_d: a2(6),
        tau: a2(7),
    }
}

const CROSSING_VALUES: usize = 41;

const WELD_VALUES: usize = 31;

fn weld_values(s: &WeldSample) -> [f64; WELD_VALUES] {
    [
        s.t,
        f64::from(s.phase),
        f64::from(u8::from(s.arc)),
        s.s,
        s.tip[0],
        s.tip[1],
        s.tip[2],
        s.seam_s,
        s.lateral,
        s.standoff,
        s.wander,
        s.angles[0],
        s.angles[1],
        s.estimate[0],
        s.estimate[1],
        s.detected[0],
        s.detected[1],
        s.placement_error,
        s.detector_error[0],
        s.detector_error[1],
        s.lane[0],
        s.lane[1],
        s.lane[2],
        s.refused,
        s.stance[0],
        s.stance[1],
        s.stance[2],
        s.stance[3],
        s.true_stance[0],
        s.true_stance[1],
        s.true_stance[2],
    ]
}

fn weld_sample(v: &[f64]) -> WeldSample {
    WeldSample {
        t: v[0],
        phase: v[1] as u8,
        arc: v[2] != 0.0,
        s: v[3],
        tip: [v[4], v[5], v[6]],
        seam_s: v[7],
        lateral: v[8],
        standoff: v[9],
        wander: v[10],
        angles: [v[11], v[12]],
        estimate: [v[13], v[14]],
        detected: [v[15], v[16]],
        placement_error: v[17],
        detector_error: [v[18], v[19]],
        lane: [v[20], v[21], v[22]],
        refused: v[23],
        stance: [v[24], v[25], v[26], v[27]],
        true_stance: [v[28], v[29], v[30]],
    }
}

fn crossing_values(s: &CrossingSample) -> [f64; CROSSING_VALUES] {
    let mut v = [0.0; CROSSING_VALUES];
    v[0] = s.t;
    v[1..4].copy_from_slice(&s.pose);
    v[4..10].copy_from_slice(&s.wheel_speed);
    v[10..13].copy_from_slice(&s.leg_extension);
    v[13..19].copy_from_slice(&s.magnet_gap);
    v[19..25].copy_from_slice(&s.magnet_pull);
    v[25] = f64::from(s.phase.0);
    v[26] = f64::from(s.phase.1);
    v[27] = s.margin;
    v[28] = s.lidar;
    v[29..35].copy_from_slice(&s.wheel_grip);
    v[35..41].copy_from_slice(&s.wheel_load);
    v
}

fn crossing_sample(v: &[f64]) -> CrossingSample {
    let take = |a: usize, b: usize| v[a..b].to_vec();
    let mut s = CrossingSample {
        t: v[0],
        pose: [v[1], v[2], v[3]],
        wheel_speed: [0.0; 6],
        leg_extension: [v[10], v[11], v[12]],
        magnet_gap: [0.0; 6],
        magnet_pull: [0.0; 6],
        wheel_load: [0.0; 6],
        wheel_grip: [0.0; 6],
        phase: (v[25] as u8, v[26] as u8),
        margin: v[27],
        lidar: v[28],
    };
    s.wheel_speed.copy_from_slice(&take(4, 10));
    s.magnet_gap.copy_from_slice(&take(13, 19));
    s.magnet_pull.copy_from_slice(&take(19, 25));
    s.wheel_grip.copy_from_slice(&take(29, 35));
    s.wheel_load.copy_from_slice(&take(35, 41));
    s
}

/// Writes `trace` to `path` (through a temporary file and a rename).
pub fn write(path: &Path, trace: &FinishedRun) -> std::io::Result<()> {
    let mut out = Vec::with_capacity(64 + 144 * (trace.platform.len() + trace.arm.len()));
    out.extend_from_slice(MAGIC);
    let text = |out: &mut Vec<u8>, s: &str| {
        out.extend_from_slice(&(s.len() as u32).to_le_bytes());
        out.extend_from_slice(s.as_bytes());
    };
    text(&mut out, &trace.name);
    out.push(match trace.kind {
        RunKind::Platform => 0,
        RunKind::Arm => 1,
        RunKind::Weld => 2,
    });
    out.push(u8::from(trace.fault.is_some()));
    let (tick, t, cause) = trace
        .fault
        .as_ref()
        .map_or((0, 0.0, ""), |f| (f.tick, f.t, f.cause.as_str()));
    out.extend_from_slice(&tick.to_le_bytes());
    out.extend_from_slice(&t.to_le_bytes());
    text(&mut out, cause);
    let rows: Vec<[f64; 18]> = match trace.kind {
        RunKind::Platform | RunKind::Weld => trace.platform.iter().map(platform_values).collect(),
        RunKind::Arm => trace.arm.iter().map(arm_values).collect(),
    };
    out.extend_from_slice(&(rows.len() as u64).to_le_bytes());
    for row in rows {
        for v in row {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out.extend_from_slice(&(trace.crossing.len() as u64).to_le_bytes());
    for s in &trace.crossing {
        for v in crossing_values(s) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    // A weld's arm and its weld record follow.
    if trace.kind == RunKind::Weld {
        out.extend_from_slice(&(trace.arm.len() as u64).to_le_bytes());
        for v in trace.arm.iter().flat_map(arm_values) {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&(trace.weld.len() as u64).to_le_bytes());
        for v in trace.weld.iter().flat_map(weld_values) {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    let tmp = path.with_extension("partial");
    std::fs::write(&tmp, out)?;
    std::fs::rename(tmp, path)
}

/// Reads bytes in order; `None` past the end.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let s = self.bytes.get(self.at..self.at + n)?;
        self.at += n;
        Some(s)
    }

    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }

    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }

    fn text(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        String::from_utf8(self.take(n)?.to_vec()).ok()
    }

    fn row(&mut self, n: usize) -> Option<Vec<f64>> {
        self.take(n * 8)?
            .chunks_exact(8)
            .map(|c| Some(f64::from_le_bytes(c.try_into().ok()?)))
            .collect()
    }
}

/// Reads a trace written by [`write`].
pub fn read(path: &Path) -> Result<FinishedRun, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read trace {}: {e}", path.display()))?;
    parse(&bytes).ok_or_else(|| format!("{} is not a complete ferroclimb trace", path.display()))
}

fn parse(bytes: &[u8]) -> Option<FinishedRun> {
    let mut r = Reader { bytes, at: 0 };
    if r.take(8)? != MAGIC {
        return None;
    }
    let name = r.text()?;
    let kind = match r.take(1)?[0] {
        0 => RunKind::Platform,
        1 => RunKind::Arm,
        2 => RunKind::Weld,
        _ => return None,
    };
    let has_fault = r.take(1)?[0] == 1;
    let tick = r.u64()?;
    let t = f64::from_le_bytes(r.take(8)?.try_into().ok()?);
    let cause = r.text()?;
    let n = r.u64()? as usize;
    let rows: Vec<Vec<f64>> = (0..n).map(|_| r.row(18)).collect::<Option<_>>()?;
    let m = r.u64()? as usize;
    let crossing = (0..m)
        .map(|_| r.row(CROSSING_VALUES).map(|v| crossing_sample(&v)))
        .collect::<Option<_>>()?;
    let (platform, mut arm) = match kind {
        RunKind::Platform | RunKind::Weld => (rows.iter().map(|v| platform_sample(v)).collect(), Vec::new()),
        RunKind::Arm => (Vec::new(), rows.iter().map(|v| arm_sample(v)).collect()),
    };
    let mut weld = Vec::new();
    if kind == RunKind::Weld {
        let n = r.u64()? as usize;
        arm = (0..n)
            .map(|_| r.row(18).map(|v| arm_sample(&v)))
            .collect::<Option<_>>()?;
        let n = r.u64()? as usize;
        weld = (0..n)
            .map(|_| r.row(WELD_VALUES).map(|v| weld_sample(&v)))
            .collect::<Option<_>>()?;
    }
    Some(FinishedRun {
        name,
        kind,
        platform,
        arm,
        crossing,
        weld,
        fault: has_fault.then_some(RunFault { tick, t, cause }),
        learned: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn traces_round_trip_bit_for_bit() {
        let p = PlatformSample {
            t: 0.1,
            pose: [1.0 / 3.0, 2.0, -0.0],
            pose_d: [4.0, 5.0, 6.0],
            error: [1e-300, 8.0, 9.0],
            s: [10.0, 11.0],
            twist: [12.0, 13.0],
            twist_d: [14.0, 15.0],
            d_hat: 16.0,
        };
        let dir = std::env::temp_dir().join(format!("ferroclimb-trace-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let trace = FinishedRun {
            name: "new".into(),
            kind: RunKind::Platform,
            platform: vec![p; 3],
            arm: vec![],
            crossing: vec![CrossingSample {
                t: 0.5,
                pose: [1.0, 2.0, 3.0],
                wheel_speed: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                leg_extension: [0.095, 0.0, -1e-9],
                magnet_gap: [0.1, 0.003, 0.003, 0.003, 0.003, 0.003],
                magnet_pull: [0.0, 781.25, 1.0, 2.0, 3.0, 4.0],
                wheel_load: [10.0, 20.0, 30.0, 0.0, 50.0, 781.0],
                wheel_grip: [0.2, 1.0, 0.25, 0.0, 0.5, 0.999],
                phase: (3, 0),
                margin: 1.83,
                lidar: 0.7,
            }],
            weld: vec![],
            fault: Some(RunFault {
                tick: 3,
                t: 0.003,
                cause: "x".into(),
            }),
            learned: None,
        };
        write(&dir.join("a.trace"), &trace).unwrap();
        assert_eq!(read(&dir.join("a.trace")).unwrap(), trace);
        let a = ArmSample {
            t: 1.0,
            q: [1.0, 2.0],
            q_d: [3.0, 4.0],
            dq: [5.0, 6.0],
            e: [7.0, 8.0],
            de: [9.0, 10.0],
            s: [11.0, 12.0],
            v_d: [13.0, 14.0],
            tau: [15.0, 16.0],
        };
        let trace = FinishedRun {
            name: "cnn".into(),
            kind: RunKind::Arm,
            platform: vec![],
            arm: vec![a; 2],
            crossing: vec![],
            weld: vec![],
            fault: None,
            learned: None,
        };
        write(&dir.join("b.trace"), &trace).unwrap();
        assert_eq!(read(&dir.join("b.trace")).unwrap(), trace);
        std::fs::write(dir.join("c.trace"), b"FCTRACE2\x03").unwrap();
        let cut = read(&dir.join("c.trace"));
        let _ = std::fs::remove_dir_all(&dir);
        assert!(cut.unwrap_err().ends_with("is not a complete ferroclimb trace"));
    }

    #[test]
    fn a_weld_trace_round_trips_with_its_arm_and_weld_records() {
        let dir = std::env::temp_dir().join(format!("ferroclimb-trace-weld-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let w = WeldSample {
            t: 1.5,
            phase: 1,
            arc: true,
            s: 0.2,
            tip: [1.0, 0.2, 0.003],
            seam_s: 0.2001,
            lateral: 1e-4,
            standoff: -2e-5,
            wander: 0.001,
            angles: [0.01, -0.02],
            estimate: [1.1e-4, f64::NAN],
            detected: [f64::NAN, f64::NAN],
            placement_error: f64::NAN,
            detector_error: [2e-5, f64::NAN],
            lane: [1.0, 0.08, 0.066],
            refused: 2.0,
            stance: [1e-3, -2e-3, 0.015, 0.0019],
            true_stance: [1.1e-3, -2.1e-3, f64::NAN],
        };
        let trace = FinishedRun {
            name: "weld".into(),
            kind: RunKind::Weld,
            platform: vec![],
            arm: vec![],
            crossing: vec![],
            weld: vec![w; 2],
            fault: None,
            learned: None,
        };
        write(&dir.join("w.trace"), &trace).unwrap();
        let back = read(&dir.join("w.trace"));
        let _ = std::fs::remove_dir_all(&dir);
        let back = back.unwrap();
        // NaN never equals itself: compare the bits.
        let bits = |t: &FinishedRun| {
            t.weld
                .iter()
                .flat_map(weld_values)
                .map(f64::to_bits)
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&back), bits(&trace));
        assert_eq!(
            (back.kind, back.weld.len(), back.name.as_str()),
            (RunKind::Weld, 2, "weld")
        );
    }
}
