//! Scenes in RON: the schema, includes with parameters, validation and spawning.
//!
//! Owns everything between a `.ron` file and the entities of a run: parsing with `serde`,
//! `Include(file, params)` templates, checks with `file:line:column` errors, and the
//! conversion of scene entries into components and pure-math parameter structs.
//!
//! Architecture invariant: no plugin code here. Which plugins a scene selects is decided by
//! the facade from `Scene::backend` and `Scene::controllers`.

pub mod error;
pub mod kind;
pub mod load;
pub mod locate;
pub mod path;
pub mod schema;
pub mod spawn;
pub mod text;
pub mod validate;
pub mod values;
pub mod weights;

pub use error::SceneError;

/// The most bytes a seam camera's frame may have: the camera topic's frame
/// (`ferroclimb_ipc::camera::FRAME_BYTES`; `tests/weld.rs` checks they agree).
pub const CAMERA_FRAME_BYTES: usize = 1 << 20;
pub use load::{LoadedScene, expand, load, load_str};
pub use schema::Scene;
