//! Foxglove's well-known message schemas, as JSON Schema, for the messages `foxglove` builds.
//!
//! Foxglove recognises a channel by its schema *name* (`foxglove.FrameTransforms`, …) and reads
//! JSON-encoded messages of these shapes; the field names, types and required fields here are
//! Foxglove's (its `schemas/jsonschema` of the foxglove-sdk), written out again for the parts
//! this crate sends. Times are `{sec, nsec}`; enums are integers.

use serde_json::{Map, Value, json};

fn number() -> Value {
    json!({"type": "number"})
}

fn integer() -> Value {
    json!({"type": "integer"})
}

fn string() -> Value {
    json!({"type": "string"})
}

/// An object with these fields, every one required.
fn object(title: &str, fields: &[(&str, Value)]) -> Value {
    let mut props = Map::new();
    for (k, v) in fields {
        props.insert((*k).to_string(), v.clone());
    }
    let required: Vec<&str> = fields.iter().map(|(k, _)| *k).collect();
    let mut o = json!({"type": "object", "properties": props, "required": required});
    if !title.is_empty() {
        o["title"] = json!(title);
    }
    o
}

fn array(items: Value) -> Value {
    json!({"type": "array", "items": items})
}

/// An integer enum of these values, by name.
fn one_of(title: &str, values: &[(&str, i64)]) -> Value {
    let cases: Vec<Value> = values.iter().map(|(t, c)| json!({"title": t, "const": c})).collect();
    json!({"title": title, "oneOf": cases})
}

fn time() -> Value {
    object(
        "time",
        &[
            ("sec", json!({"type": "integer", "minimum": 0})),
            ("nsec", json!({"type": "integer", "minimum": 0, "maximum": 999_999_999})),
        ],
    )
}

fn duration() -> Value {
    object(
        "duration",
        &[
            ("sec", integer()),
            ("nsec", json!({"type": "integer", "minimum": 0, "maximum": 999_999_999})),
        ],
    )
}

fn vector3() -> Value {
    object("foxglove.Vector3", &[("x", number()), ("y", number()), ("z", number())])
}

fn point3() -> Value {
    object("foxglove.Point3", &[("x", number()), ("y", number()), ("z", number())])
}

fn quaternion() -> Value {
    object(
        "foxglove.Quaternion",
        &[("x", number()), ("y", number()), ("z", number()), ("w", number())],
    )
}

fn pose() -> Value {
    object(
        "foxglove.Pose",
        &[("position", vector3()), ("orientation", quaternion())],
    )
}

fn color() -> Value {
    object(
        "foxglove.Color",
        &[("r", number()), ("g", number()), ("b", number()), ("a", number())],
    )
}

fn frame_transform() -> Value {
    object(
        "foxglove.FrameTransform",
        &[
            ("timestamp", time()),
            ("parent_frame_id", string()),
            ("child_frame_id", string()),
            ("translation", vector3()),
            ("rotation", quaternion()),
        ],
    )
}

/// `foxglove.FrameTransforms`.
pub fn frame_transforms() -> Value {
    object("foxglove.FrameTransforms", &[("transforms", array(frame_transform()))])
}

/// `foxglove.PoseInFrame`.
pub fn pose_in_frame() -> Value {
    object(
        "foxglove.PoseInFrame",
        &[("timestamp", time()), ("frame_id", string()), ("pose", pose())],
    )
}

/// `foxglove.JointStates` (only `name` of a joint is required).
pub fn joint_states() -> Value {
    let mut joint = object(
        "foxglove.JointState",
        &[
            ("name", string()),
            ("position", number()),
            ("velocity", number()),
            ("acceleration", number()),
            ("effort", number()),
        ],
    );
    joint["required"] = json!(["name"]);
    object(
        "foxglove.JointStates",
        &[("timestamp", time()), ("joints", array(joint))],
    )
}

/// An array of exactly `n` numbers.
fn numbers(n: usize) -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": n, "maxItems": n})
}

fn count() -> Value {
    json!({"type": "integer", "minimum": 0})
}

/// `foxglove.RawImage`: `data` is the pixels, base64 in JSON.
pub fn raw_image() -> Value {
    object(
        "foxglove.RawImage",
        &[
            ("timestamp", time()),
            ("frame_id", string()),
            ("width", count()),
            ("height", count()),
            ("encoding", string()),
            ("step", count()),
            ("data", json!({"type": "string", "contentEncoding": "base64"})),
        ],
    )
}

/// `foxglove.CameraCalibration`: how the 3-D panel projects a camera's image.
pub fn camera_calibration() -> Value {
    object(
        "foxglove.CameraCalibration",
        &[
            ("timestamp", time()),
            ("frame_id", string()),
            ("width", count()),
            ("height", count()),
            ("distortion_model", string()),
            ("D", array(number())),
            ("K", numbers(9)),
            ("R", numbers(9)),
            ("P", numbers(12)),
        ],
    )
}

/// `foxglove.Log`.
pub fn log() -> Value {
    object(
        "foxglove.Log",
        &[
            ("timestamp", time()),
            (
                "level",
                one_of(
                    "foxglove.LogLevel",
                    &[
                        ("UNKNOWN", 0),
                        ("DEBUG", 1),
                        ("INFO", 2),
                        ("WARNING", 3),
                        ("ERROR", 4),
                        ("FATAL", 5),
                    ],
                ),
            ),
            ("message", string()),
            ("name", string()),
            ("file", string()),
            ("line", json!({"type": "integer", "minimum": 0})),
        ],
    )
}

/// `foxglove.SceneUpdate`.
pub fn scene_update() -> Value {
    let primitive = |title: &str, extra: &[(&str, Value)]| {
        let mut fields = vec![("pose", pose())];
        fields.extend(extra.iter().cloned());
        object(title, &fields)
    };
    let arrow = primitive(
        "foxglove.ArrowPrimitive",
        &[
            ("shaft_length", number()),
            ("shaft_diameter", number()),
            ("head_length", number()),
            ("head_diameter", number()),
            ("color", color()),
        ],
    );
    let cube = primitive("foxglove.CubePrimitive", &[("size", vector3()), ("color", color())]);
    let sphere = primitive("foxglove.SpherePrimitive", &[("size", vector3()), ("color", color())]);
    let cylinder = primitive(
        "foxglove.CylinderPrimitive",
        &[
            ("size", vector3()),
            ("bottom_scale", number()),
            ("top_scale", number()),
            ("color", color()),
        ],
    );
    let line = object(
        "foxglove.LinePrimitive",
        &[
            (
                "type",
                one_of(
                    "foxglove.LineType",
                    &[("LINE_STRIP", 0), ("LINE_LOOP", 1), ("LINE_LIST", 2)],
                ),
            ),
            ("pose", pose()),
            ("thickness", number()),
            ("scale_invariant", json!({"type": "boolean"})),
            ("points", array(point3())),
            ("color", color()),
            ("colors", array(color())),
            ("indices", array(json!({"type": "integer", "minimum": 0}))),
        ],
    );
    let triangles = primitive(
        "foxglove.TriangleListPrimitive",
        &[
            ("points", array(point3())),
            ("color", color()),
            ("colors", array(color())),
            ("indices", array(json!({"type": "integer", "minimum": 0}))),
        ],
    );
    let text = primitive(
        "foxglove.TextPrimitive",
        &[
            ("billboard", json!({"type": "boolean"})),
            ("font_size", number()),
            ("scale_invariant", json!({"type": "boolean"})),
            ("color", color()),
            ("text", string()),
        ],
    );
    let model = primitive(
        "foxglove.ModelPrimitive",
        &[
            ("scale", vector3()),
            ("color", color()),
            ("override_color", json!({"type": "boolean"})),
            ("url", string()),
            ("media_type", string()),
            ("data", json!({"type": "string", "contentEncoding": "base64"})),
        ],
    );
    let entity = object(
        "foxglove.SceneEntity",
        &[
            ("timestamp", time()),
            ("frame_id", string()),
            ("id", string()),
            ("lifetime", duration()),
            ("frame_locked", json!({"type": "boolean"})),
            (
                "metadata",
                array(object(
                    "foxglove.KeyValuePair",
                    &[("key", string()), ("value", string())],
                )),
            ),
            ("arrows", array(arrow)),
            ("cubes", array(cube)),
            ("spheres", array(sphere)),
            ("cylinders", array(cylinder)),
            ("lines", array(line)),
            ("triangles", array(triangles)),
            ("texts", array(text)),
            ("models", array(model)),
        ],
    );
    let deletion = object(
        "foxglove.SceneEntityDeletion",
        &[
            ("timestamp", time()),
            (
                "type",
                one_of("foxglove.SceneEntityDeletionType", &[("MATCHING_ID", 0), ("ALL", 1)]),
            ),
            ("id", string()),
        ],
    );
    object(
        "foxglove.SceneUpdate",
        &[("deletions", array(deletion)), ("entities", array(entity))],
    )
}
