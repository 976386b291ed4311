//! CNN weight files in RON: `(w1: [[[..]]], b1: [..], w2: [[..]], b2: [..], wv: [[..]], bv: [..])`,
//! nested by kernel, row and column like `scenes/weights/cnn_init_seed0.ron`.

use std::path::Path;

use ferroclimb_control::cnn::{CnnShape, CnnWeights};
use serde::{Deserialize, Serialize};

use crate::{
    error::SceneError,
    schema,
    text::{parse_error, ron_options},
    values::Real,
};

/// A weights file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct WeightsFile<T> {
    w1: Vec<Vec<Vec<T>>>,
    b1: Vec<T>,
    w2: Vec<Vec<T>>,
    b2: Vec<T>,
    wv: Vec<Vec<T>>,
    bv: Vec<T>,
}

/// "a × b × c" of a nested list, or the first row length that differs.
fn dims3(v: &[Vec<Vec<Real>>]) -> Result<[usize; 3], String> {
    let rows = v.first().map_or(0, Vec::len);
    let cols = v.first().and_then(|r| r.first()).map_or(0, Vec::len);
    if v.iter().any(|k| k.len() != rows || k.iter().any(|r| r.len() != cols)) {
        return Err("rows of different lengths".into());
    }
    Ok([v.len(), rows, cols])
}

fn dims2(v: &[Vec<Real>]) -> Result<[usize; 2], String> {
    let cols = v.first().map_or(0, Vec::len);
    if v.iter().any(|r| r.len() != cols) {
        return Err("rows of different lengths".into());
    }
    Ok([v.len(), cols])
}

/// Reads a weights file and checks it against `shape`. Numbers must be finite (a NaN is
/// reported at its line and column); every layer must have the shape's dimensions.
pub fn load_weights(path: &Path, shape: &CnnShape) -> Result<CnnWeights, SceneError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| SceneError::at(path, None, format!("cannot read the weights file: {e}")))?;
    let file: WeightsFile<Real> = ron_options()
        .from_str(&text)
        .map_err(|e| parse_error(path, &text, &e))?;
    let (n, m1, k, m2, w) = (
        shape.joints,
        shape.conv1_kernels,
        shape.conv1_width,
        shape.conv2_kernels,
        shape.map_width(),
    );
    let bad = |layer: &str, found: String, expected: String| {
        let at = crate::locate::Locator::new(&text).key(&[layer]);
        SceneError::at(
            path,
            at,
            format!("layer `{layer}` is {found}; the CNN shape needs {expected}"),
        )
    };
    let show = |d: &[usize]| d.iter().map(usize::to_string).collect::<Vec<_>>().join(" × ");
    match dims3(&file.w1) {
        Ok(d) if d == [m1, n, k] => {}
        Ok(d) => return Err(bad("w1", show(&d), show(&[m1, n, k]))),
        Err(e) => return Err(bad("w1", e, show(&[m1, n, k]))),
    }
    for (layer, d, expected) in [("w2", dims2(&file.w2), [m2, w]), ("wv", dims2(&file.wv), [n, m2])] {
        match d {
            Ok(d) if d == expected => {}
            Ok(d) => return Err(bad(layer, show(&d), show(&expected))),
            Err(e) => return Err(bad(layer, e, show(&expected))),
        }
    }
    for (layer, v, expected) in [("b1", &file.b1, m1), ("b2", &file.b2, m2), ("bv", &file.bv, n)] {
        if v.len() != expected {
            return Err(bad(layer, v.len().to_string(), expected.to_string()));
        }
    }
    let flat1 = |v: &[Real]| v.iter().map(|x| x.get()).collect::<Vec<f64>>();
    let flat2 = |v: &[Vec<Real>]| v.iter().flat_map(|r| flat1(r)).collect::<Vec<f64>>();
    Ok(CnnWeights {
        w1: file.w1.iter().flat_map(|k| flat2(k)).collect(),
        b1: flat1(&file.b1),
        w2: flat2(&file.w2),
        b2: flat1(&file.b2),
        wv: flat2(&file.wv),
        bv: flat1(&file.bv),
    })
}

/// The weights as a RON weights file.
pub fn weights_text(weights: &CnnWeights, shape: &CnnShape) -> String {
    let (n, k, w, m2) = (shape.joints, shape.conv1_width, shape.map_width(), shape.conv2_kernels);
    let rows = |v: &[f64], cols: usize| v.chunks(cols).map(<[f64]>::to_vec).collect::<Vec<_>>();
    let file = WeightsFile {
        w1: weights.w1.chunks(n * k).map(|kernel| rows(kernel, k)).collect(),
        b1: weights.b1.clone(),
        w2: rows(&weights.w2, w),
        b2: weights.b2.clone(),
        wv: rows(&weights.wv, m2),
        bv: weights.bv.clone(),
    };
    let header = format!(
        "// CNN weights, shape: w1 [{}][{n}][{k}], b1 [{}], w2 [{m2}][{w}], b2 [{m2}], wv [{n}][{m2}], bv [{n}].\n",
        shape.conv1_kernels, shape.conv1_kernels
    );
    match ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::new()) {
        Ok(body) => header + &body + "\n",
        Err(e) => format!("// the weights could not be written: {e}\n"),
    }
}

/// The CNN's shape from its scene entry (two joints).
pub fn cnn_shape(spec: &schema::CnnShapeSpec) -> ferroclimb_control::cnn::CnnShape {
    ferroclimb_control::cnn::CnnShape {
        joints: 2,
        delays: spec.delays.into(),
        conv1_kernels: spec.conv1_kernels.into(),
        conv1_width: spec.conv1_width.into(),
        conv2_kernels: spec.conv2_kernels.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Loads `text` as a weights file, as `load_weights` reads one from disk, and removes the
    /// file again (a test's text is in its source; a suite run leaves nothing in the temp dir).
    fn load_text(name: &str, text: &str, shape: &CnnShape) -> Result<CnnWeights, SceneError> {
        let p = std::env::temp_dir().join(format!("ferroclimb-weights-{name}-{}.ron", std::process::id()));
        std::fs::write(&p, text).unwrap();
        let loaded = load_weights(&p, shape);
        let _ = std::fs::remove_file(&p);
        loaded
    }

    #[test]
    fn weights_round_trip_through_a_file() {
        let shape = CnnShape::PAPER;
        let w = CnnWeights::uniform(&shape, 9);
        assert_eq!(load_text("round-trip", &weights_text(&w, &shape), &shape).unwrap(), w);
    }

    #[test]
    fn wrong_shape_and_non_finite_values_name_the_layer_and_position() {
        let shape = CnnShape::PAPER;
        let good = weights_text(&CnnWeights::uniform(&shape, 1), &shape);
        let small = CnnShape {
            conv2_kernels: 4,
            ..shape
        };
        let err = load_text("shape", &good, &small).unwrap_err().to_string();
        assert!(
            err.contains(": layer `w2` is 5 × 4; the CNN shape needs 4 × 4"),
            "{err}"
        );
        let nan = good.replacen("b2: [", "b2: [NaN, ", 1);
        let err = load_text("nan", &nan, &shape).unwrap_err().to_string();
        assert!(err.contains("found NaN, expected a finite number"), "{err}");
    }
}
