//! Observation and action spaces, in Gymnasium's vocabulary.
//!
//! JSON form: `{"type": "discrete", "n": 4}` or `{"type": "box", "low": [-1, null], "high": [1, null]}`,
//! where `null` stands for an unbounded side (JSON has no infinity).

use serde::{Deserialize, Serialize};

use crate::error::DataError;

/// A space of states or actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(try_from = "RawSpace", into = "RawSpace")]
pub enum Space {
    /// The integers `0..n`, stored as one column of whole numbers.
    Discrete {
        /// Number of elements.
        n: usize,
    },
    /// A box in `R^d`; a side may be infinite.
    Box {
        /// Lower bounds, one per dimension (`-inf` allowed).
        low: Vec<f64>,
        /// Upper bounds, one per dimension (`+inf` allowed).
        high: Vec<f64>,
    },
}

impl Space {
    /// `Discrete(n)`.
    pub fn discrete(n: usize) -> Self {
        Space::Discrete { n }
    }

    /// A box with the given bounds.
    pub fn boxed(low: Vec<f64>, high: Vec<f64>) -> Self {
        Space::Box { low, high }
    }

    /// An unbounded box of dimension `d`.
    pub fn unbounded(d: usize) -> Self {
        Space::Box {
            low: vec![f64::NEG_INFINITY; d],
            high: vec![f64::INFINITY; d],
        }
    }

    /// Width of one row: 1 for a discrete space, `d` for a box.
    pub fn dim(&self) -> usize {
        match self {
            Space::Discrete { .. } => 1,
            Space::Box { low, .. } => low.len(),
        }
    }

    /// `Some(n)` for `Discrete(n)`.
    pub fn discrete_size(&self) -> Option<usize> {
        match self {
            Space::Discrete { n } => Some(*n),
            Space::Box { .. } => None,
        }
    }

    /// True for `Discrete`.
    pub fn is_discrete(&self) -> bool {
        matches!(self, Space::Discrete { .. })
    }

    /// Bounds of dimension `j`: `(0, n-1)` for a discrete space.
    pub fn bounds(&self, j: usize) -> Option<(f64, f64)> {
        match self {
            Space::Discrete { n } => (j == 0).then(|| (0.0, (*n as f64 - 1.0).max(0.0))),
            Space::Box { low, high } => Some((*low.get(j)?, *high.get(j)?)),
        }
    }

    /// Checks that the description itself is valid (n ≥ 1; equal lengths; low ≤ high; no NaN).
    pub fn validate(&self, space_name: &'static str) -> Result<(), DataError> {
        let bad = |message: String| DataError::InvalidSpace {
            space_name,
            message,
        };
        match self {
            Space::Discrete { n } if *n == 0 => Err(bad(
                "Discrete(0) has no elements; n must be at least 1".into(),
            )),
            Space::Discrete { .. } => Ok(()),
            Space::Box { low, high } => {
                if low.len() != high.len() {
                    return Err(bad(format!(
                        "low has {} entries but high has {}",
                        low.len(),
                        high.len()
                    )));
                }
                if low.is_empty() {
                    return Err(bad("a Box needs at least one dimension".into()));
                }
                for (j, (l, h)) in low.iter().zip(high).enumerate() {
                    if l.is_nan() || h.is_nan() || l > h {
                        return Err(bad(format!(
                            "dimension {j}: low {l} and high {h} do not form an interval"
                        )));
                    }
                }
                Ok(())
            }
        }
    }

    /// Short human form: `Discrete(4)` or `Box(3)`.
    pub fn describe(&self) -> String {
        match self {
            Space::Discrete { n } => format!("Discrete({n})"),
            Space::Box { low, .. } => format!("Box({})", low.len()),
        }
    }

    /// Checks that `row` is an element of the space (discrete: a whole number in range; box: the
    /// right width). Box bounds are not enforced on data: environments clip, and demonstrations may
    /// record the commanded value before the clip.
    pub fn check_row(&self, row: &[f64]) -> Result<(), RowError> {
        if row.len() != self.dim() {
            return Err(RowError::Width {
                expected: self.dim(),
                found: row.len(),
            });
        }
        for (column, &v) in row.iter().enumerate() {
            if !v.is_finite() {
                return Err(RowError::NonFinite { column, value: v });
            }
        }
        if let Space::Discrete { n } = self {
            let v = row[0];
            if v < 0.0 || v.fract() != 0.0 || v >= *n as f64 {
                return Err(RowError::OutOfSpace { value: v, n: *n });
            }
        }
        Ok(())
    }
}

/// Why a row is not an element of a space (placed into a [`DataError`] by the caller).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RowError {
    /// Wrong width.
    Width {
        /// Expected width.
        expected: usize,
        /// Found width.
        found: usize,
    },
    /// NaN or infinite entry.
    NonFinite {
        /// Column.
        column: usize,
        /// Value.
        value: f64,
    },
    /// Not an integer in `0..n`.
    OutOfSpace {
        /// Value.
        value: f64,
        /// Space size.
        n: usize,
    },
}

impl RowError {
    /// Places the error at a trajectory, step and field.
    pub fn at(
        self,
        trajectory: usize,
        step: usize,
        field: &'static str,
        space_name: &'static str,
    ) -> DataError {
        match self {
            RowError::Width { expected, found } => DataError::Ragged {
                trajectory,
                step,
                field,
                expected,
                found,
                space_name,
            },
            RowError::NonFinite { column, value } => DataError::NonFinite {
                trajectory,
                step,
                field,
                column,
                value,
            },
            RowError::OutOfSpace { value, n } => DataError::OutOfSpace {
                trajectory,
                step,
                field,
                value,
                n,
            },
        }
    }
}

/// The JSON form of a space: `null` for an unbounded side.
#[derive(Serialize, Deserialize, schemars::JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
enum RawSpace {
    /// `n` values, 0 … n − 1.
    Discrete {
        /// The number of values, a whole number ≥ 1.
        #[schemars(range(min = 1))]
        #[serde(deserialize_with = "number_of_values")]
        n: usize,
    },
    /// A box of real vectors; `null` for an unbounded side.
    Box {
        /// Lower bounds per dimension (`null`: unbounded).
        low: Vec<Option<f64>>,
        /// Upper bounds per dimension (`null`: unbounded).
        high: Vec<Option<f64>>,
    },
}

/// What a discrete space's `n` must be, in the message for any other value.
const N_RULE: &str =
    "field `n` (the number of values of a discrete space) must be a whole number ≥ 1";

/// Reads a discrete space's `n`, refusing a negative, fractional or zero value with a message that
/// names the field and the rule (serde's own would be `expected usize`).
fn number_of_values<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<usize, D::Error> {
    struct Visitor;
    impl serde::de::Visitor<'_> for Visitor {
        type Value = usize;

        fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(
                "field `n` to be a whole number ≥ 1 (the number of values of a discrete space)",
            )
        }

        fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<usize, E> {
            match usize::try_from(v) {
                Ok(n) if n >= 1 => Ok(n),
                _ => Err(E::custom(format!("invalid space: {N_RULE}; it is {v}"))),
            }
        }

        fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<usize, E> {
            match u64::try_from(v) {
                Ok(v) => self.visit_u64(v),
                Err(_) => Err(E::custom(format!("invalid space: {N_RULE}; it is {v}"))),
            }
        }

        fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<usize, E> {
            Err(E::custom(format!("invalid space: {N_RULE}; it is {v}")))
        }

        fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<usize, E> {
            Err(E::custom(format!(
                "invalid space: {N_RULE}; it is the string {v:?}"
            )))
        }
    }
    deserializer.deserialize_any(Visitor)
}

impl TryFrom<RawSpace> for Space {
    type Error = String;

    fn try_from(raw: RawSpace) -> Result<Self, String> {
        let space = match raw {
            RawSpace::Discrete { n } => Space::Discrete { n },
            RawSpace::Box { low, high } => Space::Box {
                low: low
                    .into_iter()
                    .map(|x| x.unwrap_or(f64::NEG_INFINITY))
                    .collect(),
                high: high
                    .into_iter()
                    .map(|x| x.unwrap_or(f64::INFINITY))
                    .collect(),
            },
        };
        space.validate("the").map_err(|e| match e {
            DataError::InvalidSpace { message, .. } => format!("invalid space: {message}"),
            other => other.to_string(),
        })?;
        Ok(space)
    }
}

impl From<Space> for RawSpace {
    fn from(space: Space) -> Self {
        let finite = |v: Vec<f64>| v.into_iter().map(|x| x.is_finite().then_some(x)).collect();
        match space {
            Space::Discrete { n } => RawSpace::Discrete { n },
            Space::Box { low, high } => RawSpace::Box {
                low: finite(low),
                high: finite(high),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_round_trip_with_unbounded_sides() {
        let s = Space::boxed(vec![-1.0, f64::NEG_INFINITY], vec![1.0, f64::INFINITY]);
        let text = serde_json::to_string(&s).unwrap();
        assert_eq!(
            text,
            r#"{"type":"box","low":[-1.0,null],"high":[1.0,null]}"#
        );
        let back: Space = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn discrete_rows_must_be_whole_numbers_in_range() {
        let s = Space::discrete(3);
        assert!(s.check_row(&[2.0]).is_ok());
        assert!(matches!(
            s.check_row(&[3.0]),
            Err(RowError::OutOfSpace { .. })
        ));
        assert!(matches!(
            s.check_row(&[0.5]),
            Err(RowError::OutOfSpace { .. })
        ));
        assert!(matches!(
            s.check_row(&[-1.0]),
            Err(RowError::OutOfSpace { .. })
        ));
        assert!(matches!(
            s.check_row(&[f64::NAN]),
            Err(RowError::NonFinite { .. })
        ));
        assert!(matches!(
            s.check_row(&[1.0, 2.0]),
            Err(RowError::Width { .. })
        ));
    }

    #[test]
    fn invalid_spaces_are_refused_when_read() {
        let err =
            serde_json::from_str::<Space>(r#"{"type":"box","low":[1],"high":[0]}"#).unwrap_err();
        assert!(err.to_string().contains("do not form an interval"), "{err}");
        assert!(serde_json::from_str::<Space>(r#"{"type":"discrete","n":0}"#).is_err());
        for n in ["-4", "0", "2.5", "\"4\""] {
            let err = serde_json::from_str::<Space>(&format!(r#"{{"type":"discrete","n":{n}}}"#))
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("field `n`") && err.contains("a whole number ≥ 1"),
                "{n}: {err}"
            );
        }
        let s: Space = serde_json::from_str(r#"{"type":"discrete","n":4}"#).unwrap();
        assert_eq!(s, Space::discrete(4));
        assert!(serde_json::from_str::<Space>(r#"{"type":"ring","n":3}"#).is_err());
    }

    #[test]
    fn invalid_spaces_are_refused() {
        assert!(Space::discrete(0).validate("action").is_err());
        assert!(
            Space::boxed(vec![1.0], vec![0.0])
                .validate("action")
                .is_err()
        );
        assert!(
            Space::boxed(vec![0.0], vec![1.0, 2.0])
                .validate("action")
                .is_err()
        );
        assert!(
            Space::boxed(vec![0.0], vec![1.0])
                .validate("action")
                .is_ok()
        );
    }
}
