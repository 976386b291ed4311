//! A message checked against its JSON Schema: the part of JSON Schema that Foxglove's
//! well-known schemas use (`type`, `properties`, `required`, `items`, `minItems`, `maxItems`,
//! `oneOf` of `const`s, `minimum`, `maximum`, a string's base64 `contentEncoding`). Stricter than a viewer: a field the schema does not name is an error,
//! so a misspelt field is caught rather than ignored.

use serde_json::Value;

/// Where `value` breaks `schema`, as `path: problem`; `Ok` when it does not.
pub fn validate(schema: &Value, value: &Value) -> Result<(), String> {
    at(schema, value, "$")
}

fn at(schema: &Value, value: &Value, path: &str) -> Result<(), String> {
    if let Some(cases) = schema.get("oneOf").and_then(Value::as_array) {
        return if cases.iter().any(|c| c.get("const") == Some(value)) {
            Ok(())
        } else {
            Err(format!("{path}: {value} is none of {}", consts(cases)))
        };
    }
    match schema.get("type").and_then(Value::as_str) {
        Some("object") => {
            let o = value
                .as_object()
                .ok_or_else(|| format!("{path}: expected an object, got {value}"))?;
            let props = schema.get("properties").and_then(Value::as_object);
            for r in schema.get("required").and_then(Value::as_array).into_iter().flatten() {
                let r = r.as_str().unwrap_or_default();
                if !o.contains_key(r) {
                    return Err(format!("{path}: missing `{r}`"));
                }
            }
            for (k, v) in o {
                let sub = props
                    .and_then(|p| p.get(k))
                    .ok_or_else(|| format!("{path}: `{k}` is not a field of {}", title(schema)))?;
                at(sub, v, &format!("{path}.{k}"))?;
            }
            Ok(())
        }
        Some("array") => {
            let a = value
                .as_array()
                .ok_or_else(|| format!("{path}: expected an array, got {value}"))?;
            let len = a.len() as u64;
            if let Some(min) = schema.get("minItems").and_then(Value::as_u64)
                && len < min
            {
                return Err(format!("{path}: {len} items, fewer than {min}"));
            }
            if let Some(max) = schema.get("maxItems").and_then(Value::as_u64)
                && len > max
            {
                return Err(format!("{path}: {len} items, more than {max}"));
            }
            match schema.get("items") {
                Some(items) => a
                    .iter()
                    .enumerate()
                    .try_for_each(|(i, v)| at(items, v, &format!("{path}[{i}]"))),
                None => Ok(()),
            }
        }
        Some("number") => bounded(schema, value, path, value.as_f64(), "a number"),
        Some("integer") => {
            let n = value
                .as_i64()
                .map(|n| n as f64)
                .or_else(|| value.as_u64().map(|n| n as f64));
            bounded(schema, value, path, n, "an integer")
        }
        Some("string") => {
            let text = value
                .as_str()
                .ok_or_else(|| format!("{path}: expected a string, got {value}"))?;
            if schema.get("contentEncoding").and_then(Value::as_str) == Some("base64") {
                use base64::Engine;
                base64::engine::general_purpose::STANDARD
                    .decode(text)
                    .map_err(|e| format!("{path}: not base64 ({e})"))?;
            }
            Ok(())
        }
        Some("boolean") => value
            .is_boolean()
            .then_some(())
            .ok_or_else(|| format!("{path}: expected true or false, got {value}")),
        Some(other) => Err(format!("{path}: the schema's type `{other}` is not checked here")),
        None => Ok(()),
    }
}

fn bounded(schema: &Value, value: &Value, path: &str, n: Option<f64>, what: &str) -> Result<(), String> {
    let n = n.ok_or_else(|| format!("{path}: expected {what}, got {value}"))?;
    if let Some(min) = schema.get("minimum").and_then(Value::as_f64)
        && n < min
    {
        return Err(format!("{path}: {value} is below {min}"));
    }
    if let Some(max) = schema.get("maximum").and_then(Value::as_f64)
        && n > max
    {
        return Err(format!("{path}: {value} is above {max}"));
    }
    Ok(())
}

fn consts(cases: &[Value]) -> String {
    let c: Vec<String> = cases
        .iter()
        .filter_map(|c| c.get("const").map(Value::to_string))
        .collect();
    c.join(", ")
}

fn title(schema: &Value) -> &str {
    schema.get("title").and_then(Value::as_str).unwrap_or("the object")
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn what_breaks_a_schema_is_named_by_its_path() {
        let s = crate::schemas::pose_in_frame();
        let good = json!({"timestamp": {"sec": 1, "nsec": 5}, "frame_id": "surface",
            "pose": {"position": {"x": 0.0, "y": 1, "z": 2.5}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}});
        assert_eq!(validate(&s, &good), Ok(()));
        let mut v = good.clone();
        v["pose"]["position"]["x"] = Value::Null; // what a NaN becomes in JSON
        assert_eq!(
            validate(&s, &v),
            Err("$.pose.position.x: expected a number, got null".into())
        );
        let mut v = good.clone();
        v["timestamp"]["nsec"] = json!(1_000_000_000u64);
        assert_eq!(
            validate(&s, &v),
            Err("$.timestamp.nsec: 1000000000 is above 999999999".into())
        );
        let mut v = good.clone();
        v["timestamp"]["sec"] = json!(1.5);
        assert!(validate(&s, &v).unwrap_err().contains("expected an integer"));
        let mut v = good.clone();
        v.as_object_mut().unwrap().remove("frame_id");
        assert_eq!(validate(&s, &v), Err("$: missing `frame_id`".into()));
        let mut v = good;
        v["frameid"] = json!("x");
        assert_eq!(
            validate(&s, &v),
            Err("$: `frameid` is not a field of foxglove.PoseInFrame".into())
        );
        let log = crate::schemas::log();
        let entry =
            json!({"timestamp": {"sec": 0, "nsec": 0}, "level": 7, "message": "m", "name": "n", "file": "", "line": 0});
        assert_eq!(
            validate(&log, &entry),
            Err("$.level: 7 is none of 0, 1, 2, 3, 4, 5".into())
        );
        let calibration = crate::schemas::camera_calibration();
        let mut c = json!({"timestamp": {"sec": 0, "nsec": 0}, "frame_id": "camera", "width": 4, "height": 4,
            "distortion_model": "", "D": [], "K": vec![1.0; 9], "R": vec![1.0; 9], "P": vec![1.0; 12]});
        assert_eq!(validate(&calibration, &c), Ok(()));
        c["K"] = json!(vec![1.0; 8]);
        assert_eq!(validate(&calibration, &c), Err("$.K: 8 items, fewer than 9".into()));
        let image = crate::schemas::raw_image();
        let mut i = json!({"timestamp": {"sec": 0, "nsec": 0}, "frame_id": "camera", "width": 2, "height": 1,
            "encoding": "mono8", "step": 2, "data": "AAE="});
        assert_eq!(validate(&image, &i), Ok(()));
        i["data"] = json!("AA*=");
        assert!(validate(&image, &i).unwrap_err().starts_with("$.data: not base64"));
    }
}
