//! Reading back the job records a run folder keeps (`jobs/<variant>/seed-<s>.json`), for
//! `optinf run --resume`. Every field is required: a damaged record is a typed error naming the
//! field, never a job silently read as empty.

use optinf_framework::data::{Dataset, Trajectory};
use optinf_framework::error::{Error, Result};
use serde::de::DeserializeOwned;
use serde_json::Value;

/// A saved job record.
#[derive(Debug, Clone, Copy)]
pub struct SavedJob<'a>(pub &'a Value);

impl SavedJob<'_> {
    /// The field `name`, deserialised.
    pub fn field<T: DeserializeOwned>(&self, name: &str) -> Result<T> {
        let v = self.0.get(name).ok_or_else(|| {
            Error::input(
                "saved job",
                format!("field `{name}` is missing; remove the job file to run the job again"),
            )
        })?;
        serde_json::from_value(v.clone()).map_err(|e| {
            Error::input(
                "saved job",
                format!("field `{name}`: {e}; remove the job file to run the job again"),
            )
        })
    }

    /// A data set saved as its demonstrations-file text in the field `name`.
    pub fn dataset(&self, name: &str) -> Result<Dataset> {
        let text: String = self.field(name)?;
        Dataset::from_json_str(&text, &format!("saved job {name}"))
    }

    /// The evaluation rollouts (none when the job kept none).
    pub fn rollouts(&self) -> Result<Vec<Trajectory>> {
        match self.0.get("rollouts") {
            Some(Value::String(_)) => Ok(self.dataset("rollouts")?.into_trajectories()),
            _ => Ok(Vec::new()),
        }
    }
}
