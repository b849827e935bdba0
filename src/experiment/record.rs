//! Job records: what a job gives back, as data. A record holds everything the run folder needs
//! from its job (models, data, rollouts, metrics, summary, warnings), so that a job never writes
//! the folder: the driver does, from the records (locally, or as they arrive from a cluster).
//!
//! A record serialises to one JSON document (`jobs/<id>.json` in the run folder), tagged by its
//! experiment kind. Reading one back is strict: every field is required, and a damaged record
//! is a typed error naming the field and the fix.

use optinf_framework::error::{Error, Result};
use optinf_framework::io::{from_value, read_text};
use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::comparison::ComparisonJob;
use super::imitation::ImitationRecord;
use super::reinforcement::RlRecord;

/// The record of one job.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum JobRecord {
    /// An imitation job: demonstrations, the EM fit, the evaluation.
    Imitation(ImitationRecord),
    /// A reinforcement job: the RL loop's iterations, the final model, the evaluation.
    Reinforcement(RlRecord),
    /// One method of a comparison on one map and seed.
    Comparison(ComparisonJob),
}

impl JobRecord {
    /// The variant.
    pub fn variant(&self) -> &str {
        match self {
            JobRecord::Imitation(r) => &r.variant,
            JobRecord::Reinforcement(r) => &r.variant,
            JobRecord::Comparison(r) => &r.variant,
        }
    }

    /// The seed.
    pub fn seed(&self) -> u64 {
        match self {
            JobRecord::Imitation(r) => r.seed,
            JobRecord::Reinforcement(r) => r.seed,
            JobRecord::Comparison(r) => r.seed,
        }
    }

    /// The warnings of the job (EM's, and the RL loop's with their iteration).
    pub fn warnings(&self) -> &[String] {
        match self {
            JobRecord::Imitation(r) => &r.warnings,
            JobRecord::Reinforcement(r) => &r.warnings,
            JobRecord::Comparison(_) => &[],
        }
    }

    /// The record as the run folder keeps it.
    pub fn to_json_string(&self) -> String {
        // Records hold numbers, strings and data sets, which always serialise.
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// A record from its JSON text; `place` names the source in errors.
    pub fn from_json_str(text: &str, place: &str) -> Result<Self> {
        let value: Value = serde_json::from_str(text).map_err(|e| Error::json(place, &e))?;
        from_value(value).map_err(|e| {
            Error::input(
                place,
                format!(
                    "not a job record this build reads ({}); remove the file to run the job again",
                    e.at("record")
                ),
            )
        })
    }

    /// Reads a record file.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        JobRecord::from_json_str(&read_text(path)?, &path.display().to_string())
    }
}
