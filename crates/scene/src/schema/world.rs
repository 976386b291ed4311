//! The world: the steel surface, gravity and the obstacles on it.

use serde::{Deserialize, Serialize};

use crate::values::{NonNegative, Positive, Real};

/// The world: the steel surface and gravity. The kinematic model backend does not use it
/// (it has no forces); physics backends do.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct World {
    /// Gravity vector in the world frame, m/s².
    #[serde(default = "default_gravity")]
    pub gravity: (Real, Real, Real),
    /// The steel surface the robot is on.
    #[serde(default = "default_surface")]
    pub surface: Surface,
    /// Wheel–surface friction coefficient (physics backends).
    #[serde(default = "default_friction")]
    pub friction: Positive,
    /// Obstacles on the surface (physics backends).
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
    /// Weld seams in the steel.
    #[serde(default)]
    pub seams: Vec<SeamSpec>,
}

/// A weld seam: a drawn line on the surface (its unrolled coordinates, the frame poses are in),
/// the V groove cut along it, and how far the real joint wanders from the drawing.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Seam")]
pub struct SeamSpec {
    /// Its name, for the weld controller to name it. Letters, digits, `_` and `-`.
    pub name: String,
    /// The drawn line's points (x, y), m: at least two, consecutive points apart.
    pub points: Vec<(Real, Real)>,
    /// Each interior point's corner radius, m: the corner is rounded by an arc of that radius
    /// tangent to both segments (0 keeps it sharp). One per interior point, or none (all sharp).
    #[serde(default)]
    pub radii: Vec<NonNegative>,
    /// The groove.
    pub groove: GrooveSpec,
    /// The fit-up: how the real joint departs from the drawn line (none if absent).
    #[serde(default)]
    pub fit_up: Option<FitUpSpec>,
}

/// A butt joint's V groove.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "Groove")]
pub struct GrooveSpec {
    /// Width at the plate surface, m.
    pub width: Positive,
    /// Depth to the root, m.
    pub depth: Positive,
    /// Root gap, m (less than the width).
    #[serde(default = "zero_non_negative")]
    pub gap: NonNegative,
}

/// The real joint's wander from the drawn line: smooth, seeded, at most `amplitude`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(rename = "FitUp")]
pub struct FitUpSpec {
    /// Largest departure, m.
    pub amplitude: NonNegative,
    /// Longest wavelength along the seam, m.
    pub wavelength: Positive,
    /// Seed of the wander's phases.
    #[serde(default)]
    pub seed: u64,
    /// The real joint turned off its drawn line about the seam's start, degrees (positive to
    /// the line's left): plates set down off their layout. Less than 30 either way.
    #[serde(default = "super::zero_real")]
    pub skew_deg: Real,
}

fn zero_non_negative() -> NonNegative {
    NonNegative::new(0.0).expect("zero")
}

impl Default for World {
    fn default() -> Self {
        Self {
            gravity: default_gravity(),
            surface: default_surface(),
            friction: default_friction(),
            obstacles: Vec::new(),
            seams: Vec::new(),
        }
    }
}

/// An obstacle on the surface, in the surface frame the pose is measured in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Obstacle {
    /// A box standing on the surface: a weld seam, a stiffener.
    Bar {
        /// Centre on the surface (x, y), m.
        centre: (Real, Real),
        /// Extent along x and y, m.
        size: (Positive, Positive),
        /// Height above the surface, m.
        height: Positive,
    },
}

/// The steel surface.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Surface {
    /// A plane through the origin with this normal (pointing away from the steel).
    Plane {
        /// Normal vector.
        normal: (Real, Real, Real),
    },
    /// A cylindrical hull of this radius, axis along the world z.
    Cylinder {
        /// Radius, m.
        radius: Positive,
    },
}

fn default_gravity() -> (Real, Real, Real) {
    let r = |v| Real::new(v).expect("finite");
    (r(0.0), r(-9.81), r(0.0))
}

fn default_surface() -> Surface {
    let r = |v| Real::new(v).expect("finite");
    Surface::Plane {
        normal: (r(0.0), r(0.0), r(1.0)),
    }
}

fn default_friction() -> Positive {
    Positive::new(0.6).expect("positive")
}
