//! Outputs of arm runs: CSV, metrics (docs/equations.md §3) and the §4.3 claims.

use std::collections::BTreeMap;

use ferroclimb_control::metrics as m;
use ferroclimb_core::ArmSample;
use serde::Serialize;

use crate::{
    claims::{Claim, Verdict},
    metrics::{BySignal, Settling, THRESHOLDS},
};

/// The header of an arm trace.
pub const ARM_HEADER: &str = "t,q2,q3,q2_d,q3_d,dq2,dq3,e2,e3,s2,s3,vd2,vd3,tau2,tau3";

/// The arm trace as CSV text, every number at full precision.
pub fn arm_csv(samples: &[ArmSample]) -> String {
    crate::csv::table(
        ARM_HEADER,
        samples.iter().map(|s| {
            [
                s.t, s.q[0], s.q[1], s.q_d[0], s.q_d[1], s.dq[0], s.dq[1], s.e[0], s.e[1], s.s[0], s.s[1], s.v_d[0],
                s.v_d[1], s.tau[0], s.tau[1],
            ]
        }),
    )
}

/// The metrics of one arm run.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ArmMetrics {
    /// Control ticks recorded.
    pub ticks: usize,
    /// Settling of |e2|, |e3|, of both together (`e`, the larger of the two) and of both
    /// velocity errors together (`de`), per threshold.
    pub settling: BySignal<BTreeMap<String, Settling>>,
    /// Max |e| over both joints on [0, 0.5] s: the transient a warm start changes.
    pub max_error_until_0_5s: Option<f64>,
    /// Max |e| over both joints after 0.5 s (`null` if the run ended before; so for every
    /// window below).
    pub max_error_after_0_5s: Option<f64>,
    /// Max |e| over both joints after 1 s.
    pub max_error_after_1s: Option<f64>,
    /// RMS of e2 and e3 on [1, 10] s.
    pub rms_error_1_10s: BySignal<Option<f64>>,
    /// Total variation of τ2 and τ3 on [1, 10] s.
    pub total_variation_tau_1_10s: BySignal<Option<f64>>,
    /// HFrms(> 50 Hz) of τ2 and τ3 on [1, 10] s.
    pub hf_rms_tau_above_50hz_1_10s: BySignal<Option<f64>>,
    /// Max |τ| over the run, N·m.
    pub max_abs_tau: f64,
    /// The latched fault that ended the run early, if any.
    pub fault: Option<String>,
}

impl ArmMetrics {
    /// Computes the metrics of an arm trace taken every `dt` seconds.
    pub fn compute(samples: &[ArmSample], dt: f64, fault: Option<String>) -> Self {
        let col = |f: &dyn Fn(&ArmSample) -> f64| samples.iter().map(f).collect::<Vec<f64>>();
        let t = col(&|s| s.t);
        let mut signals: BySignal<Vec<f64>> = BTreeMap::new();
        signals.insert("e2", col(&|s| s.e[0]));
        signals.insert("e3", col(&|s| s.e[1]));
        signals.insert("e", col(&|s| s.e[0].abs().max(s.e[1].abs())));
        signals.insert("de", col(&|s| s.de[0].abs().max(s.de[1].abs())));
        let settling = signals
            .iter()
            .map(|(name, x)| {
                (
                    *name,
                    THRESHOLDS
                        .iter()
                        .map(|&thr| (thr.to_string(), m::settling_time(&t, x, thr).into()))
                        .collect(),
                )
            })
            .collect();
        let window = |x: &[f64]| -> Vec<f64> {
            t.iter()
                .zip(x)
                .filter(|(ti, _)| **ti >= 1.0 && **ti <= 10.0)
                .map(|(_, v)| *v)
                .collect()
        };
        let tau = [col(&|s| s.tau[0]), col(&|s| s.tau[1])];
        let both = &signals["e"];
        Self {
            ticks: samples.len(),
            settling,
            max_error_until_0_5s: t
                .iter()
                .zip(both)
                .filter(|(ti, _)| **ti <= 0.5)
                .map(|(_, v)| *v)
                .reduce(f64::max),
            max_error_after_0_5s: m::max_abs_after(&t, both, 0.5),
            max_error_after_1s: m::max_abs_after(&t, both, 1.0),
            rms_error_1_10s: [("e2", &signals["e2"]), ("e3", &signals["e3"])]
                .into_iter()
                .map(|(n, x)| (n, m::rms_between(&t, x, 1.0, 10.0)))
                .collect(),
            total_variation_tau_1_10s: [("tau2", &tau[0]), ("tau3", &tau[1])]
                .into_iter()
                .map(|(n, x)| {
                    (
                        n,
                        Some(window(x)).filter(|w| w.len() > 1).map(|w| m::total_variation(&w)),
                    )
                })
                .collect(),
            hf_rms_tau_above_50hz_1_10s: [("tau2", &tau[0]), ("tau3", &tau[1])]
                .into_iter()
                .map(|(n, x)| {
                    (
                        n,
                        Some(window(x))
                            .filter(|w| w.len() > 1)
                            .map(|w| m::high_frequency_rms(&w, dt, 50.0)),
                    )
                })
                .collect(),
            max_abs_tau: tau.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs())),
            fault,
        }
    }

    /// Settling time of `signal` at `threshold`.
    pub fn settling_at(&self, signal: &str, threshold: f64) -> Option<f64> {
        self.settling.get(signal)?.get(&threshold.to_string())?.time()
    }
}

fn show(t: Option<f64>) -> String {
    t.map_or("never".into(), |t| format!("{t:.3} s"))
}

/// A number, or `n/a` for a window the run did not reach.
fn num(x: Option<f64>) -> String {
    x.map_or("n/a".into(), |v| format!("{v:.2e}"))
}

/// The sum, or the largest, of a map's values; `None` if any is missing.
fn sum(map: &BySignal<Option<f64>>) -> Option<f64> {
    map.values().copied().sum()
}

fn largest(map: &BySignal<Option<f64>>) -> Option<f64> {
    map.values().try_fold(0.0f64, |a, b| b.map(|b| a.max(b)))
}

/// The §4.3 claims for `cnn` against the traditional `smc`, with `smc_robust` and the
/// output-layer-per-sample CNN (`variant`) shown beside them when present.
pub fn arm_claims(
    cnn: &ArmMetrics,
    smc: &ArmMetrics,
    robust: Option<&ArmMetrics>,
    variant: Option<&ArmMetrics>,
) -> Vec<Claim> {
    let mut claims = Vec::new();
    let (te, tde) = (cnn.settling_at("e", 0.01), cnn.settling_at("de", 0.01));
    let also = |sig: &str| {
        variant.map_or(String::new(), |v| {
            format!("; cnn_output_per_sample {}", show(v.settling_at(sig, 0.01)))
        })
    };
    claims.push(Claim {
        claim: "q2, q3 converge within 0.5 s with errors not above 0.01".into(),
        measured: format!(
            "t(max|e|<0.01) {}; max |e| after 0.5 s {}, after 1 s {} (smc {}, {}){}",
            show(te),
            num(cnn.max_error_after_0_5s),
            num(cnn.max_error_after_1s),
            num(smc.max_error_after_0_5s),
            num(smc.max_error_after_1s),
            also("e")
        ),
        verdict: if te.is_some_and(|t| t <= 0.5) {
            Verdict::Holds
        } else {
            Verdict::DoesNotHold
        },
    });
    claims.push(Claim {
        claim: "q̇2, q̇3 converge within 0.5 s with errors not above 0.01".into(),
        measured: format!(
            "t(max|ė|<0.01) {} (smc {}){}",
            show(tde),
            show(smc.settling_at("de", 0.01)),
            also("de")
        ),
        verdict: if tde.is_some_and(|t| t <= 0.5) {
            Verdict::Holds
        } else {
            Verdict::DoesNotHold
        },
    });
    let tv = |m: &ArmMetrics| sum(&m.total_variation_tau_1_10s);
    let hf = |m: &ArmMetrics| largest(&m.hf_rms_tau_above_50hz_1_10s);
    let robust_text = robust.map_or(String::new(), |r| {
        format!("; smc_robust TV {}, HFrms {}", num(tv(r)), num(hf(r)))
    });
    claims.push(Claim {
        claim: "the CNN-SMC control signal is smoother than the traditional SMC's (TV of τ on [1, 10] s)".into(),
        measured: format!(
            "TV τ2+τ3: cnn {}, smc {}; HFrms(>50 Hz) max: cnn {}, smc {}{robust_text}",
            num(tv(cnn)),
            num(tv(smc)),
            num(hf(cnn)),
            num(hf(smc))
        ),
        verdict: if matches!((tv(cnn), tv(smc)), (Some(a), Some(b)) if a < b) {
            Verdict::Holds
        } else {
            Verdict::DoesNotHold
        },
    });
    let rms = |m: &ArmMetrics| largest(&m.rms_error_1_10s);
    let robust_rms = robust.map_or(String::new(), |r| format!(", smc_robust {}", num(rms(r))));
    claims.push(Claim {
        claim: "the CNN compensation tracks more accurately than the traditional SMC (RMS e on [1, 10] s)".into(),
        measured: format!(
            "max over joints of RMS e: cnn {}, smc {}{robust_rms}",
            num(rms(cnn)),
            num(rms(smc))
        ),
        verdict: if matches!((rms(cnn), rms(smc)), (Some(a), Some(b)) if a < b) {
            Verdict::Holds
        } else {
            Verdict::DoesNotHold
        },
    });
    claims
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn csv_has_the_arm_columns_and_exact_numbers() {
        let s = ArmSample {
            t: 0.5,
            q: [1.0 / 3.0, 2.0],
            q_d: [0.1, 0.2],
            dq: [0.0, -1.0],
            e: [0.3, 0.4],
            de: [0.0, 0.0],
            s: [1e-9, -2.0],
            v_d: [0.5, 0.6],
            tau: [-304.25, 12.0],
        };
        let text = arm_csv(&[s]);
        let row: Vec<f64> = text
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(text.lines().next(), Some(ARM_HEADER));
        assert_eq!(row.len(), 15);
        assert_eq!(row[1].to_bits(), (1.0f64 / 3.0).to_bits());
        assert_eq!(row[13], -304.25);
    }
}
