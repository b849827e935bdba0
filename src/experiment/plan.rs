//! The plan of an experiment: its variants (every combination of its sweeps' values) and its
//! jobs, each with a stable id.
//!
//! A job is the unit of work and of distribution: it is named by its id alone, runs from the
//! experiment spec and that id, and gives back a record (see [`super::record`]). Ids are paths
//! of the run folder: `<variant>/seed-<s>` (imitation and reinforcement) and
//! `<variant>/method-<m>/seed-<s>` (comparison); the record of a job is `jobs/<id>.json`.

use optinf_framework::error::Result;
use serde_json::Value;

use super::spec::{ExperimentKind, ExperimentSpec};

/// One variant: the spec with one combination of the sweeps' values applied.
#[derive(Debug, Clone)]
pub struct Variant {
    /// `main` without sweeps, else `<sweep>-<label>` joined by `_` (e.g. `options-3`).
    pub name: String,
    /// The spec of the variant (its sweeps removed).
    pub spec: ExperimentSpec,
}

/// One job of the plan.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Job {
    /// The stable id (a relative path, see the module docs).
    pub id: String,
    /// Index of its variant.
    pub variant: usize,
    /// Index of its method (comparisons).
    pub method: Option<usize>,
    /// The seed.
    pub seed: u64,
}

/// The variants of an experiment, the first sweep varying slowest. `value` is the spec's JSON
/// (after the quick patch); each variant's spec is parsed from it with the variant's values set.
pub fn variants(
    spec: &ExperimentSpec,
    value: &Value,
    parse: impl Fn(&Value, &str) -> Result<ExperimentSpec>,
) -> Result<Vec<Variant>> {
    let sweeps = spec.sweep.as_ref().map(|s| s.list()).unwrap_or_default();
    if sweeps.is_empty() {
        return Ok(vec![Variant {
            name: "main".to_string(),
            spec: spec.clone(),
        }]);
    }
    let mut combos: Vec<Vec<usize>> = vec![Vec::new()];
    for s in &sweeps {
        combos = combos
            .into_iter()
            .flat_map(|c| {
                (0..s.values.len()).map(move |i| {
                    let mut c = c.clone();
                    c.push(i);
                    c
                })
            })
            .collect();
    }
    combos
        .into_iter()
        .map(|c| {
            let mut patched = value.clone();
            let mut names = Vec::new();
            for (s, i) in sweeps.iter().zip(&c) {
                s.apply(*i, &mut patched)?;
                names.push(format!("{}-{}", s.name, s.label(*i)));
            }
            // The patched spec keeps its sweeps out of the variant.
            if let Value::Object(o) = &mut patched {
                o.remove("sweep");
            }
            let name = names.join("_");
            let spec = parse(&patched, &format!("sweep variant {name}"))?;
            Ok(Variant { name, spec })
        })
        .collect()
}

/// The jobs: every variant × (method ×) seed, in this order.
pub fn jobs(kind: ExperimentKind, seeds: &[u64], variants: &[Variant]) -> Vec<Job> {
    let mut out = Vec::new();
    for (v, variant) in variants.iter().enumerate() {
        let methods = match kind {
            ExperimentKind::Comparison => variant.spec.methods.as_ref().map_or(0, Vec::len),
            _ => 0,
        };
        if kind == ExperimentKind::Comparison {
            for m in 0..methods {
                for &seed in seeds {
                    out.push(Job {
                        id: format!("{}/method-{m}/seed-{seed}", variant.name),
                        variant: v,
                        method: Some(m),
                        seed,
                    });
                }
            }
        } else {
            for &seed in seeds {
                out.push(Job {
                    id: format!("{}/seed-{seed}", variant.name),
                    variant: v,
                    method: None,
                    seed,
                });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn variant(name: &str) -> Variant {
        let spec: ExperimentSpec = serde_json::from_value(serde_json::json!({
            "name": "x", "environment": {"type": "grid"}
        }))
        .unwrap();
        Variant {
            name: name.into(),
            spec,
        }
    }

    #[test]
    fn job_ids_are_stable_paths() {
        let vs = [variant("options-2"), variant("options-4")];
        let jobs = jobs(ExperimentKind::Imitation, &[0, 7], &vs);
        let ids: Vec<&str> = jobs.iter().map(|j| j.id.as_str()).collect();
        assert_eq!(
            ids,
            [
                "options-2/seed-0",
                "options-2/seed-7",
                "options-4/seed-0",
                "options-4/seed-7"
            ]
        );
        assert_eq!(jobs[3].variant, 1);
        assert_eq!(jobs[3].seed, 7);
    }
}
