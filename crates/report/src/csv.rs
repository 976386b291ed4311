//! CSV traces, one row per control tick, every number at full precision.

use std::{fmt::Write as _, io::Write as _, path::Path};

use ferroclimb_core::PlatformSample;

use crate::ReportError;

/// The header of a platform trace.
pub const PLATFORM_HEADER: &str = "t,x,y,theta,x_d,y_d,theta_d,x_e,y_e,theta_e,s1,s2,v,omega,d_hat";

/// A header line and one line per row. `f64`'s `Display` is the shortest text that reads back
/// to the same bits, so nothing is lost.
pub fn table<const N: usize>(header: &str, rows: impl ExactSizeIterator<Item = [f64; N]>) -> String {
    let mut out = String::with_capacity(64 + rows.len() * N * 14);
    out.push_str(header);
    out.push('\n');
    for values in rows {
        for (i, v) in values.iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            let _ = write!(out, "{v}");
        }
        out.push('\n');
    }
    out
}

/// The platform trace as CSV text.
pub fn platform_csv(samples: &[PlatformSample]) -> String {
    table(
        PLATFORM_HEADER,
        samples.iter().map(|s| {
            [
                s.t,
                s.pose[0],
                s.pose[1],
                s.pose[2],
                s.pose_d[0],
                s.pose_d[1],
                s.pose_d[2],
                s.error[0],
                s.error[1],
                s.error[2],
                s.s[0],
                s.s[1],
                s.twist[0],
                s.twist[1],
                s.d_hat,
            ]
        }),
    )
}

/// Writes `text` to `path` through a temporary file and a rename, so a crash never leaves a
/// half-written file under the final name.
pub fn write_atomic(path: &Path, text: &[u8]) -> Result<(), ReportError> {
    let io = |source| ReportError::Io {
        path: path.display().to_string(),
        source,
    };
    let tmp = path.with_extension("partial");
    let mut f = std::fs::File::create(&tmp).map_err(io)?;
    f.write_all(text).map_err(io)?;
    f.sync_all().map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_read_back_to_the_same_bits() {
        let s = PlatformSample {
            t: 0.001,
            pose: [1.0 / 3.0, -2.5e-17, std::f64::consts::PI],
            pose_d: [0.1, 0.2, 0.3],
            error: [1e-300, -0.0, 7.0],
            s: [0.5, -0.25],
            twist: [1.5, 1.0],
            twist_d: [1.5, 1.0],
            d_hat: 0.06,
        };
        let text = platform_csv(&[s]);
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(PLATFORM_HEADER));
        let row: Vec<f64> = lines.next().unwrap().split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(row.len(), 15);
        assert_eq!(row[1].to_bits(), (1.0f64 / 3.0).to_bits());
        assert_eq!(row[2].to_bits(), (-2.5e-17f64).to_bits());
        assert_eq!(row[7].to_bits(), 1e-300f64.to_bits());
    }
}
