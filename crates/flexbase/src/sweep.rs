//! Parameter sweeps over a scenario file: the Cartesian product of values for dotted
//! scenario keys (`plant.base_stiffness_scale`, `controller.variant`, …), each grid point
//! a [`ScenarioSpec`] of its own.
//!
//! A key is set generically on the parsed TOML document ([`set_key`]), which then
//! deserializes into [`ScenarioSpec`] as a file would: an unknown key or a value of the
//! wrong type is rejected by the same `deny_unknown_fields` schema, and the error names
//! the key and the value ([`SweepError::Value`]). Values ([`parse_value`]) are TOML-like
//! scalars — integers, floats (`1e4`, `nan` and `inf` parse, and the scenario's own
//! validation then rejects them where they are invalid), `true`/`false`, bare or quoted
//! strings — or vectors `[a;b;c]` (`;` or `,` between entries, nesting for rows:
//! `[[1;0];[0;1]]`). An element of an existing array is a key too:
//! `controller.stiffness[0]`.
//!
//! The library runs nothing and reads no file: the caller builds each point's spec
//! against its model and simulates it. Every point is independent and deterministic, so
//! a sweep run serially or in parallel gives bit-identical results.
//!
//! ```
//! use flexbase::sweep::{Sweep, SweepAxis};
//! let axes = vec![
//!     SweepAxis::parse("plant.base_stiffness_scale=0.5,1,1.5").unwrap(),
//!     SweepAxis::parse("controller.variant=proposed,reference").unwrap(),
//! ];
//! let sweep = Sweep::new(flexbase::scenario::PAPER_SIM1, axes).unwrap();
//! assert_eq!(sweep.len(), 6);
//! let spec = sweep.spec(5).unwrap(); // the last point: scale 1.5, reference
//! assert_eq!(spec.plant.unwrap().base_stiffness_scale, Some(1.5));
//! assert_eq!(spec.controller.variant.as_deref(), Some("reference"));
//! ```

use toml::Table;
/// A swept value: a TOML value (re-exported, so callers need no `toml` dependency).
pub use toml::Value;

use crate::scenario::ScenarioSpec;

/// A sweep that cannot be set up: each variant names the `--set` text, key or value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SweepError {
    /// An assignment that is not `KEY=V1,V2,…`.
    #[error("`{assignment}`: {message}")]
    Syntax {
        /// The assignment as given.
        assignment: String,
        /// What is wrong.
        message: String,
    },
    /// A key path that cannot be set (empty segment, through a non-table, bad index).
    #[error("key `{key}`: {message}")]
    Key {
        /// The dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// A value the scenario schema rejects for this key (wrong type, unknown key).
    #[error("`{key}` = `{value}`: {message}")]
    Value {
        /// The dotted key.
        key: String,
        /// The value, as formatted by [`format_value`].
        value: String,
        /// The schema's message.
        message: String,
    },
    /// The same key in two assignments.
    #[error("key `{key}` is swept twice")]
    DuplicateKey {
        /// The dotted key.
        key: String,
    },
    /// The scenario text itself does not parse.
    #[error("{0}")]
    Scenario(String),
    /// More grid points than [`MAX_SWEEP_POINTS`] (every point is built before any runs).
    #[error(
        "the grid has {points} points (the product of the --set value counts); at most {limit} \
         are accepted"
    )]
    TooManyPoints {
        /// The product of the axes' lengths (saturated at `u128::MAX`).
        points: u128,
        /// The limit.
        limit: usize,
    },
}

/// The most grid points a sweep may have: each is built (its scenario and models, a few
/// kB) before any runs, and each simulation takes seconds to minutes.
pub const MAX_SWEEP_POINTS: usize = 10_000;

/// One swept key and its values, in the order given.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepAxis {
    /// Dotted key path, e.g. `plant.base_stiffness_scale`.
    pub key: String,
    /// The values.
    pub values: Vec<Value>,
}

impl SweepAxis {
    /// Parses `KEY=V1,V2,…` (commas inside brackets separate vector entries, not values).
    ///
    /// # Errors
    /// No `=`, an empty key or value, unbalanced brackets ([`SweepError::Syntax`]), or a
    /// malformed key path ([`SweepError::Key`]).
    pub fn parse(assignment: &str) -> Result<Self, SweepError> {
        let syntax = |message: &str| SweepError::Syntax {
            assignment: shorten(assignment),
            message: message.into(),
        };
        let (key, values) =
            assignment.split_once('=').ok_or_else(|| syntax("expected KEY=V1,V2,…"))?;
        let key = key.trim();
        parse_key(key)?;
        let values = split_top_level(values, &[','])
            .map_err(|m| syntax(&m))?
            .iter()
            .map(|v| parse_value(v))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|m| syntax(&m))?;
        Ok(SweepAxis { key: key.to_string(), values })
    }

    /// The values formatted by [`format_value`].
    pub fn labels(&self) -> Vec<String> {
        self.values.iter().map(format_value).collect()
    }
}

/// Parses one sweep value (see the module docs): `[…]` a vector, `true`/`false`, an
/// integer, a float, `"…"` or `'…'` a string, anything else a bare string.
///
/// # Errors
/// An empty value or entry, unbalanced brackets, or brackets nested deeper than
/// [`MAX_VALUE_DEPTH`].
pub fn parse_value(text: &str) -> Result<Value, String> {
    let (mut depth, mut deepest) = (0usize, 0usize);
    for c in text.chars() {
        match c {
            '[' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            ']' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    if deepest > MAX_VALUE_DEPTH {
        return Err(format!(
            "brackets nested {deepest} deep; at most {MAX_VALUE_DEPTH} levels are accepted"
        ));
    }
    parse_nested(text)
}

/// The most characters of a `--set` text quoted in a message.
const MAX_QUOTED_CHARS: usize = 80;

/// `text`, cut at [`MAX_QUOTED_CHARS`] characters with a count of the rest.
fn shorten(text: &str) -> String {
    let count = text.chars().count();
    if count <= MAX_QUOTED_CHARS {
        return text.to_string();
    }
    let head: String = text.chars().take(MAX_QUOTED_CHARS).collect();
    format!("{head}… ({} more characters)", count - MAX_QUOTED_CHARS)
}

/// The deepest bracket nesting of a sweep value (a matrix needs 2).
pub const MAX_VALUE_DEPTH: usize = 8;

/// [`parse_value`] once the nesting is known to be bounded.
fn parse_nested(text: &str) -> Result<Value, String> {
    let t = text.trim();
    if t.is_empty() {
        return Err("empty value".into());
    }
    if let Some(inner) = t.strip_prefix('[') {
        let inner =
            inner.strip_suffix(']').ok_or_else(|| format!("`{}`: missing `]`", shorten(t)))?;
        if inner.trim().is_empty() {
            return Ok(Value::Array(Vec::new()));
        }
        let items = split_top_level(inner, &[',', ';'])?;
        return Ok(Value::Array(items.iter().map(|s| parse_nested(s)).collect::<Result<_, _>>()?));
    }
    if t.contains(']') {
        return Err(format!("`{}`: unbalanced `]`", shorten(t)));
    }
    for quote in ['"', '\''] {
        if t.len() >= 2 && t.starts_with(quote) && t.ends_with(quote) {
            return Ok(Value::String(t[1..t.len() - 1].to_string()));
        }
    }
    Ok(match t {
        "true" => Value::Boolean(true),
        "false" => Value::Boolean(false),
        _ => {
            if let Ok(i) = t.parse::<i64>() {
                Value::Integer(i)
            } else if let Ok(x) = t.parse::<f64>() {
                Value::Float(x)
            } else {
                Value::String(t.to_string())
            }
        }
    })
}

/// A value as it appears in sweep reports: numbers in Rust's shortest round-trip form
/// (`1`, `0.75`, `NaN`), strings bare, vectors as `[a;b;c]`.
pub fn format_value(value: &Value) -> String {
    match value {
        Value::String(s) => s.clone(),
        Value::Integer(i) => i.to_string(),
        Value::Float(x) => x.to_string(),
        Value::Boolean(b) => b.to_string(),
        Value::Array(a) => {
            format!("[{}]", a.iter().map(format_value).collect::<Vec<_>>().join(";"))
        }
        other => other.to_string(),
    }
}

/// Splits at the separators outside brackets; every piece must be non-empty.
fn split_top_level(text: &str, separators: &[char]) -> Result<Vec<String>, String> {
    let (mut pieces, mut current, mut depth) = (Vec::new(), String::new(), 0usize);
    for c in text.chars() {
        match c {
            '[' => depth += 1,
            ']' => {
                depth = depth
                    .checked_sub(1)
                    .ok_or_else(|| format!("`{}`: unbalanced `]`", shorten(text)))?
            }
            _ => {}
        }
        if depth == 0 && separators.contains(&c) {
            pieces.push(std::mem::take(&mut current));
        } else {
            current.push(c);
        }
    }
    if depth != 0 {
        return Err(format!("`{}`: missing `]`", shorten(text)));
    }
    pieces.push(current);
    if let Some(k) = pieces.iter().position(|p| p.trim().is_empty()) {
        return Err(format!("`{}`: entry {k} is empty", shorten(text)));
    }
    Ok(pieces)
}

/// One segment of a key path: a name and the array indices after it (`stiffness[0]`).
struct Segment<'a> {
    name: &'a str,
    indices: Vec<usize>,
}

fn parse_key(key: &str) -> Result<Vec<Segment<'_>>, SweepError> {
    let bad = |message: String| SweepError::Key { key: key.into(), message };
    if key.is_empty() {
        return Err(bad("empty key".into()));
    }
    key.split('.')
        .map(|segment| {
            let (name, mut rest) = match segment.find('[') {
                Some(i) => (&segment[..i], &segment[i..]),
                None => (segment, ""),
            };
            let valid = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == '-';
            if name.is_empty() || !name.chars().all(valid) {
                return Err(bad(format!("`{segment}` is not a key name")));
            }
            let mut indices = Vec::new();
            while !rest.is_empty() {
                let close =
                    rest.find(']').ok_or_else(|| bad(format!("`{segment}`: missing `]`")))?;
                let index = rest[1..close].parse::<usize>().map_err(|_| {
                    bad(format!("`{segment}`: `{}` is not an index", &rest[1..close]))
                })?;
                indices.push(index);
                rest = &rest[close + 1..];
                if !rest.is_empty() && !rest.starts_with('[') {
                    return Err(bad(format!("`{segment}` is not a key name")));
                }
            }
            Ok(Segment { name, indices })
        })
        .collect()
}

fn kind(value: &Value) -> &'static str {
    value.type_str()
}

/// Sets the dotted `key` in `doc` to `value`, creating missing tables on the way
/// (`plant.payload.mass` creates `[plant.payload]`). An index (`stiffness[1]`) must name
/// an element of an existing array.
///
/// # Errors
/// A malformed key, a key through a value that is not a table, an index out of range
/// ([`SweepError::Key`]).
pub fn set_key(doc: &mut Table, key: &str, value: Value) -> Result<(), SweepError> {
    let segments = parse_key(key)?;
    let bad = |message: String| SweepError::Key { key: key.into(), message };
    let mut table = doc;
    let last = segments.len() - 1;
    for (k, segment) in segments.iter().enumerate() {
        let path = segments[..=k].iter().map(|s| s.name).collect::<Vec<_>>().join(".");
        if k == last && segment.indices.is_empty() {
            table.insert(segment.name.to_string(), value);
            return Ok(());
        }
        let mut slot = if segment.indices.is_empty() {
            table.entry(segment.name.to_string()).or_insert_with(|| Value::Table(Table::new()))
        } else {
            table
                .get_mut(segment.name)
                .ok_or_else(|| bad(format!("`{path}` is not set, so it has no elements")))?
        };
        for (d, &index) in segment.indices.iter().enumerate() {
            let Value::Array(array) = slot else {
                return Err(bad(format!("`{path}` is a {}, not an array", kind(slot))));
            };
            let len = array.len();
            slot = array.get_mut(index).ok_or_else(|| {
                bad(format!("index {index} is out of range: `{path}` has {len} entries"))
            })?;
            if k == last && d + 1 == segment.indices.len() {
                *slot = value;
                return Ok(());
            }
        }
        match slot {
            Value::Table(t) => table = t,
            other => return Err(bad(format!("`{path}` is a {}, not a table", kind(other)))),
        }
    }
    unreachable!("the last segment returns")
}

/// A scenario document and the swept keys. Points are numbered row-major: the first
/// key varies slowest, as in nested loops written in the order of the keys.
#[derive(Clone, Debug)]
pub struct Sweep {
    base: Table,
    axes: Vec<SweepAxis>,
}

impl Sweep {
    /// The sweep of `scenario_text` (a scenario file's contents) over `axes`.
    ///
    /// Every value is checked on its own against the scenario schema (the base document
    /// with only that key set), so an unknown key or a wrongly typed value is reported
    /// with its key and value before anything runs.
    ///
    /// # Errors
    /// A scenario that does not parse, no axis, an axis without values, a key swept
    /// twice, a key that cannot be set, or a value the schema rejects.
    pub fn new(scenario_text: &str, axes: Vec<SweepAxis>) -> Result<Self, SweepError> {
        let base: Table = toml::from_str(scenario_text)
            .map_err(|e| SweepError::Scenario(crate::io::toml_error_message(scenario_text, &e)))?;
        if axes.is_empty() {
            return Err(SweepError::Syntax {
                assignment: String::new(),
                message: "give at least one KEY=V1,V2,… to sweep".into(),
            });
        }
        let points = axes
            .iter()
            .try_fold(1u128, |p, a| p.checked_mul(a.values.len() as u128))
            .unwrap_or(u128::MAX);
        if points > MAX_SWEEP_POINTS as u128 {
            return Err(SweepError::TooManyPoints { points, limit: MAX_SWEEP_POINTS });
        }
        for (i, axis) in axes.iter().enumerate() {
            if axis.values.is_empty() {
                return Err(SweepError::Key { key: axis.key.clone(), message: "no values".into() });
            }
            if axes[..i].iter().any(|a| a.key == axis.key) {
                return Err(SweepError::DuplicateKey { key: axis.key.clone() });
            }
            for value in &axis.values {
                check_key_value(&base, &axis.key, value)?;
            }
        }
        Ok(Sweep { base, axes })
    }

    /// The swept keys and their values.
    pub fn axes(&self) -> &[SweepAxis] {
        &self.axes
    }

    /// Number of grid points (the product of the axes' lengths).
    pub fn len(&self) -> usize {
        self.axes.iter().map(|a| a.values.len()).product()
    }

    /// Whether the grid is empty (never, for a built sweep).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The value index of each axis at point `index` (first axis slowest).
    ///
    /// # Panics
    /// `index >= self.len()` (a caller bug).
    #[track_caller]
    pub fn indices(&self, index: usize) -> Vec<usize> {
        assert!(index < self.len(), "sweep point {index} of {}", self.len());
        let mut rest = index;
        let mut out = vec![0; self.axes.len()];
        for (k, axis) in self.axes.iter().enumerate().rev() {
            out[k] = rest % axis.values.len();
            rest /= axis.values.len();
        }
        out
    }

    /// `(key, value label)` of each axis at point `index`.
    #[track_caller]
    pub fn assignments(&self, index: usize) -> Vec<(String, String)> {
        self.indices(index)
            .iter()
            .zip(&self.axes)
            .map(|(&i, a)| (a.key.clone(), format_value(&a.values[i])))
            .collect()
    }

    /// The scenario document of point `index`: the base with every swept key set.
    ///
    /// # Errors
    /// A combination of keys that cannot be set together (one key turning a table the
    /// other goes through into a scalar).
    #[track_caller]
    pub fn document(&self, index: usize) -> Result<Table, SweepError> {
        let mut doc = self.base.clone();
        for (&i, axis) in self.indices(index).iter().zip(&self.axes) {
            set_key(&mut doc, &axis.key, axis.values[i].clone())?;
        }
        Ok(doc)
    }

    /// The parsed scenario of point `index` (not yet built against its model).
    ///
    /// # Errors
    /// As [`Sweep::document`], or a combination the schema rejects
    /// ([`SweepError::Value`] naming every key of the point).
    #[track_caller]
    pub fn spec(&self, index: usize) -> Result<ScenarioSpec, SweepError> {
        let doc = self.document(index)?;
        to_spec(doc).map_err(|message| {
            let (keys, values): (Vec<_>, Vec<_>) = self.assignments(index).into_iter().unzip();
            SweepError::Value { key: keys.join(", "), value: values.join(", "), message }
        })
    }
}

/// Whether `base` with `key` set to `value` is still a scenario: the key's path and the
/// value's type and shape (a [`SweepError::Value`] naming both otherwise). The one check of
/// a swept or sampled key before any run.
pub(crate) fn check_key_value(base: &Table, key: &str, value: &Value) -> Result<(), SweepError> {
    let mut doc = base.clone();
    set_key(&mut doc, key, value.clone())?;
    to_spec(doc).map(|_| ()).map_err(|message| SweepError::Value {
        key: key.to_string(),
        value: format_value(value),
        message,
    })
}

/// The scenario a TOML document describes; serde's message on one line.
pub(crate) fn to_spec(doc: Table) -> Result<ScenarioSpec, String> {
    // serde's message ends with "\nin `key`"; keep it on one line.
    doc.try_into::<ScenarioSpec>().map_err(|e| e.to_string().trim().replace('\n', " "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_as_toml_scalars_and_vectors() {
        assert_eq!(parse_value("1"), Ok(Value::Integer(1)));
        assert_eq!(parse_value(" 0.75 "), Ok(Value::Float(0.75)));
        assert_eq!(parse_value("1e4"), Ok(Value::Float(1e4)));
        assert_eq!(parse_value("true"), Ok(Value::Boolean(true)));
        assert_eq!(parse_value("proposed"), Ok(Value::String("proposed".into())));
        assert_eq!(parse_value("\"1\""), Ok(Value::String("1".into())));
        let v = parse_value("[100;100, 50.5]").unwrap();
        assert_eq!(format_value(&v), "[100;100;50.5]");
        let m = parse_value("[[1;0];[0;1]]").unwrap();
        assert_eq!(format_value(&m), "[[1;0];[0;1]]");
        assert!(matches!(parse_value("nan"), Ok(Value::Float(x)) if x.is_nan()));
        for bad in ["", "[1;2", "1]", "[1;;2]", "[[1]"] {
            assert!(parse_value(bad).is_err(), "`{bad}` parsed");
        }
    }

    #[test]
    fn assignments_split_values_outside_brackets() {
        let a = SweepAxis::parse("controller.stiffness=[100,100,50],[200;200;100]").unwrap();
        assert_eq!(a.key, "controller.stiffness");
        assert_eq!(a.labels(), ["[100;100;50]", "[200;200;100]"]);
        for bad in ["plant.base_stiffness_scale", "=1,2", "a..b=1", "a=1,,2", "a[x]=1", "a=[1"] {
            assert!(SweepAxis::parse(bad).is_err(), "`{bad}` parsed");
        }
    }

    #[test]
    fn set_key_creates_tables_and_sets_elements() {
        let mut doc: Table = toml::from_str("[a]\nv = [1.0, 2.0]\ns = \"x\"\n").unwrap();
        set_key(&mut doc, "b.c.d", Value::Integer(3)).unwrap();
        assert_eq!(doc["b"]["c"]["d"], Value::Integer(3));
        set_key(&mut doc, "a.v[1]", Value::Float(5.0)).unwrap();
        assert_eq!(doc["a"]["v"][1], Value::Float(5.0));
        let err =
            |k: &str| set_key(&mut doc.clone(), k, Value::Integer(0)).unwrap_err().to_string();
        assert!(err("a.v[2]").contains("out of range"), "{}", err("a.v[2]"));
        assert!(err("a.s.t").contains("`a.s` is a string, not a table"), "{}", err("a.s.t"));
        assert!(err("a.s[0]").contains("not an array"), "{}", err("a.s[0]"));
        assert!(err("a.w[0]").contains("not set"), "{}", err("a.w[0]"));
    }
}
