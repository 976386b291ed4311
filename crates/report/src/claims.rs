//! The paper's §4.1 claims, each with the value measured here and a verdict.

use serde::Serialize;

use crate::metrics::{PlatformMetrics, Settling};

/// Whether a claim held in this run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The measured value meets the claim.
    Holds,
    /// It does not.
    DoesNotHold,
}

impl Verdict {
    fn of(ok: bool) -> Self {
        if ok { Self::Holds } else { Self::DoesNotHold }
    }

    /// The verdict as printed.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Holds => "holds",
            Self::DoesNotHold => "does not hold",
        }
    }
}

/// One claim of the paper.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Claim {
    /// The claim, in the paper's words where possible.
    pub claim: String,
    /// How it was measured and what came out.
    pub measured: String,
    /// Verdict.
    pub verdict: Verdict,
}

fn show(s: Option<Settling>) -> String {
    match s.and_then(Settling::time) {
        Some(t) => format!("{t:.3} s"),
        None => "never".into(),
    }
}

/// The latest settling time among `signals` at `thr` (None if any never settles).
fn worst(m: &PlatformMetrics, signals: &[&str], thr: f64) -> Option<f64> {
    signals
        .iter()
        .try_fold(0.0f64, |acc, s| m.settling_at(s, thr)?.time().map(|t| acc.max(t)))
}

fn within(m: &PlatformMetrics, signals: &[&str], thr: f64, limit: f64) -> bool {
    worst(m, signals, thr).is_some_and(|t| t <= limit)
}

/// The §4.1 claims for the proposed controller `new` against the `traditional` one.
pub fn platform_claims(new: &PlatformMetrics, traditional: &PlatformMetrics, d_true: f64) -> Vec<Claim> {
    let pose = ["x_e", "y_e", "theta_e"];
    let twist = ["v_e", "omega_e"];
    let mut claims = Vec::new();

    claims.push(Claim {
        claim: "X, Y, θ errors converge within 2 s (|e| < 0.01)".into(),
        measured: format!(
            "t(|e|<0.01): x_e {}, y_e {}, θ_e {}; max |e| after 2 s {:.2e}",
            show(new.settling_at("x_e", 0.01)),
            show(new.settling_at("y_e", 0.01)),
            show(new.settling_at("theta_e", 0.01)),
            new.max_error_after_2s.values().flatten().fold(0.0f64, |a, b| a.max(*b)),
        ),
        verdict: Verdict::of(within(new, &pose, 0.01, 2.0)),
    });

    let d_end = new.d_hat_final.unwrap_or(f64::NAN);
    claims.push(Claim {
        claim: format!("d̂ converges from 0.06 m to {d_true} m within 1 s (|d̂ − d| < 0.001)"),
        measured: format!(
            "t(|d̂−d|<0.001) {}, t(|d̂−d|<0.01) {}; d̂ at the end {d_end:.5} m",
            show(new.settling_at("d_hat_e", 0.001)),
            show(new.settling_at("d_hat_e", 0.01)),
        ),
        verdict: Verdict::of(within(new, &["d_hat_e"], 0.001, 1.0)),
    });

    claims.push(Claim {
        claim: "v and ω converge within 1 s (|v_e|, |ω_e| < 0.01)".into(),
        measured: format!(
            "t(|·|<0.01): v_e {}, ω_e {}",
            show(new.settling_at("v_e", 0.01)),
            show(new.settling_at("omega_e", 0.01)),
        ),
        verdict: Verdict::of(within(new, &twist, 0.01, 1.0)),
    });

    let get = |map: &std::collections::BTreeMap<&'static str, f64>, k: &str| map.get(k).copied().unwrap_or(f64::NAN);
    let (hf_n, hf_t) = (&new.hf_rms_above_50hz_after_2s, &traditional.hf_rms_above_50hz_after_2s);
    let ratio_v = get(hf_n, "v") / get(hf_t, "v");
    let ratio_w = get(hf_n, "omega") / get(hf_t, "omega");
    claims.push(Claim {
        claim: "the new reaching law removes chattering (HFrms > 50 Hz on t ≥ 2 s at most 1/10 of traditional)".into(),
        measured: format!(
            "t ≥ 2 s: HFrms v {:.2e} vs {:.2e} (×{ratio_v:.1e}), ω {:.2e} vs {:.2e} (×{ratio_w:.1e}), \
             TV v {:.3} vs {:.1}, ω {:.3} vs {:.1}; whole run incl. the t = 0 transient: HFrms v {:.2e} vs {:.2e}, ω {:.2e} vs {:.2e}",
            get(hf_n, "v"),
            get(hf_t, "v"),
            get(hf_n, "omega"),
            get(hf_t, "omega"),
            get(&new.total_variation_after_2s, "v"),
            get(&traditional.total_variation_after_2s, "v"),
            get(&new.total_variation_after_2s, "omega"),
            get(&traditional.total_variation_after_2s, "omega"),
            get(&new.hf_rms_above_50hz, "v"),
            get(&traditional.hf_rms_above_50hz, "v"),
            get(&new.hf_rms_above_50hz, "omega"),
            get(&traditional.hf_rms_above_50hz, "omega"),
        ),
        verdict: Verdict::of(ratio_v <= 0.1 && ratio_w <= 0.1),
    });

    let (tn, tt) = (worst(new, &pose, 0.01), worst(traditional, &pose, 0.01));
    claims.push(Claim {
        claim: "the new controller tracks faster than the traditional one".into(),
        measured: format!(
            "latest t(|e|<0.01) over x_e, y_e, θ_e: new {}, traditional {}",
            tn.map_or("never".into(), |t| format!("{t:.3} s")),
            tt.map_or("never".into(), |t| format!("{t:.3} s")),
        ),
        verdict: Verdict::of(match (tn, tt) {
            (Some(a), Some(b)) => a < b,
            (Some(_), None) => true,
            _ => false,
        }),
    });
    claims
}

/// The claims as a plain-text table.
pub fn table(claims: &[Claim]) -> String {
    let mut out = String::from("| claim | measured | verdict |\n|---|---|---|\n");
    for c in claims {
        out.push_str(&format!("| {} | {} | {} |\n", c.claim, c.measured, c.verdict.as_str()));
    }
    out
}
