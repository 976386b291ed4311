//! The run settings: step, duration, seed and output folder.

use serde::{Deserialize, Serialize};

use crate::values::Positive;

/// Run settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// Control period dt, s. It must divide the duration.
    pub dt: Positive,
    /// Duration, s.
    pub duration: Positive,
    /// Seed of every random draw in the run.
    #[serde(default)]
    pub seed: u64,
    /// Output folder; `--out` overrides it. Empty means `out/<scene name>`.
    #[serde(default)]
    pub output: String,
    /// Robustness sweep: run every arm controller once per nominal-mass scale (named
    /// `<name>@<scale>`), instead of once at its own `nominal_mass_scale`.
    #[serde(default)]
    pub nominal_mass_sweep: Vec<Positive>,
}
