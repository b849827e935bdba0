//! `optinf score`: log-likelihood, posteriors and the most likely option path of data under a model.

use std::path::{Path, PathBuf};

use optinf_framework::em::{PreparedData, e_step, most_likely_paths};
use optinf_framework::io::write_atomic;
use optinf_framework::{Dataset, Error, OptionModel};
use serde_json::json;

use super::{check_output, overwrite};

/// Run-length form of an option path: `o2×12 o0×30 …`.
fn runs(options: &[usize]) -> String {
    let mut out = Vec::new();
    let mut i = 0;
    while i < options.len() {
        let j = options[i..]
            .iter()
            .position(|o| *o != options[i])
            .map_or(options.len(), |p| i + p);
        out.push(format!("o{}×{}", options[i], j - i));
        i = j;
    }
    out.join(" ")
}

pub fn run(
    model_path: &Path,
    data_path: &Path,
    posteriors: Option<&Path>,
    segment: bool,
    force: bool,
    plugins: &[PathBuf],
) -> Result<(), Error> {
    if let Some(p) = posteriors {
        check_output(p, force)?;
    }
    let spec = OptionModel::read_spec(model_path)?;
    let mut all = plugins.to_vec();
    all.extend(optinf::resolve_plugins(model_path, &spec.plugins));
    let registry = optinf::registry_with_plugins(&all)?;
    let model = OptionModel::build(&spec, &registry, None, None)
        .map_err(|e| e.within(model_path.display()))?;
    let data = Dataset::read(data_path)?;
    let in_data = |e: Error| e.within(data_path.display());
    let prepared = PreparedData::new(&model, &data).map_err(in_data)?;
    let e = e_step(&model, &prepared).map_err(in_data)?;
    println!("trajectory  steps  log-likelihood");
    for (i, (p, t)) in e.posteriors.iter().zip(data.trajectories()).enumerate() {
        println!("{i:>10}  {:>5}  {:>14.4}", t.len(), p.log_likelihood());
    }
    println!(
        "{:>10}  {:>5}  {:>14.4}",
        "total",
        data.total_steps(),
        e.log_likelihood
    );
    if segment {
        let paths = most_likely_paths(&model, &prepared).map_err(in_data)?;
        println!("most likely option paths (Viterbi):");
        for (i, p) in paths.iter().enumerate() {
            println!("{i:>10}: {}", runs(&p.options));
        }
    }
    if let Some(path) = posteriors {
        let k = model.options();
        let trajectories: Vec<_> = e
            .posteriors
            .iter()
            .map(|p| {
                json!({
                    "log_likelihood": p.log_likelihood(),
                    "stay": (0..p.steps()).map(|t| p.stay(t).to_vec()).collect::<Vec<_>>(),
                    "switch": (0..p.steps()).map(|t| p.switch(t).to_vec()).collect::<Vec<_>>(),
                })
            })
            .collect();
        let doc = json!({
            "format": "optinf-posteriors",
            "version": 1,
            "options": k,
            "description": "stay[t][o] = p(o_t = o, b_t = 0 | τ); switch[t][o] = p(o_t = o, b_t = 1 | τ)",
            "trajectories": trajectories,
        });
        write_atomic(path, doc.to_string().as_bytes(), overwrite(force))?;
        eprintln!("posteriors written to {}", path.display());
    }
    Ok(())
}
