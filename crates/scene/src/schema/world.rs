//! The world: the steel surface, gravity and the obstacles on it.

use serde::{Deserialize, Serialize};

use crate::values::{Positive, Real};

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
}

impl Default for World {
    fn default() -> Self {
        Self {
            gravity: default_gravity(),
            surface: default_surface(),
            friction: default_friction(),
            obstacles: Vec::new(),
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
