//! `optinf fit`: imitation learning by EM.

use std::path::{Path, PathBuf};

use optinf_framework::em::{IterationReport, fit};
use optinf_framework::{Dataset, Error, OptionModel};
use serde_json::json;

use super::{check_output, overwrite};

fn format_usage(v: &[f64]) -> String {
    v.iter()
        .map(|u| format!("{u:.2}"))
        .collect::<Vec<_>>()
        .join(" ")
}

pub fn run(
    spec_path: &Path,
    data_path: &Path,
    out: &Path,
    seed: Option<u64>,
    force: bool,
    quiet: bool,
    plugins: &[PathBuf],
) -> Result<(), Error> {
    check_output(out, force)?;
    let spec = OptionModel::read_spec(spec_path)?;
    let mut all = plugins.to_vec();
    all.extend(optinf::resolve_plugins(spec_path, &spec.plugins));
    let (registry, loaded) = optinf::registry_and_plugins(&all)?;
    if !quiet {
        super::run::print_loaded(&loaded);
    }
    let data = Dataset::read(data_path)?;
    let seed = seed.unwrap_or(spec.seed);
    let mut observer = |r: &IterationReport| -> Result<(), Error> {
        if !quiet {
            let change = r
                .relative_change
                .map_or("-".to_string(), |c| format!("{c:.2e}"));
            eprintln!(
                "{:>5}  {:>16.4}  {:>10}  {}",
                r.iteration,
                r.log_likelihood,
                change,
                format_usage(&r.option_usage)
            );
        }
        Ok(())
    };
    let header = |k: usize| {
        if !quiet {
            eprintln!(
                "fitting {k} options to {} trajectories ({} steps) from {}",
                data.len(),
                data.total_steps(),
                data_path.display()
            );
            if spec.em.restarts > 1 {
                eprintln!(
                    "{} restarts; the one with the highest log-likelihood is shown",
                    spec.em.restarts
                );
            }
            eprintln!(
                "{:>5}  {:>16}  {:>10}  option usage",
                "iter", "log-likelihood", "rel.change"
            );
        }
    };
    let (mut model, outcome, auto) = if let Some(auto) = spec.options.auto() {
        // The number of options is chosen from the data; the chosen fit's iterations are shown.
        let mut spec = spec.clone();
        spec.seed = seed;
        if !quiet {
            eprintln!(
                "choosing the number of options ({}, {} to {}) for {} trajectories",
                serde_json::to_value(auto.strategy)
                    .unwrap_or_default()
                    .as_str()
                    .unwrap_or("?"),
                auto.min,
                auto.max,
                data.len()
            );
        }
        let fit = optinf_framework::select::fit_auto(
            &spec,
            &registry,
            &data,
            &mut |r: &IterationReport| {
                if r.iteration == 0 {
                    header(r.option_usage.len());
                }
                observer(r)
            },
        )
        .map_err(|e| e.within(spec_path.display()))?;
        if !quiet {
            eprint!("{}", fit.report.table());
            eprintln!(
                "chose {} options in {:.1} s",
                fit.report.chosen, fit.report.seconds
            );
        }
        let summary = optinf_framework::select::fitted_summary(auto, &fit.report);
        (fit.model, fit.outcome, Some(summary))
    } else {
        let mut model = OptionModel::for_data(&spec, &registry, &data)
            .map_err(|e| e.within(spec_path.display()))?;
        header(model.options());
        let outcome = fit(
            &mut model,
            &data,
            None,
            &spec.init,
            seed,
            &spec.em,
            &mut observer,
        )
        .map_err(|e| e.within(data_path.display()))?;
        (model, outcome, None)
    };
    if !quiet {
        for w in &outcome.warnings {
            eprintln!("warning: {w}");
        }
    }
    let mut summary = json!({
        "data": data_path.display().to_string(),
        "seed": seed,
        "init": spec.init,
        "em_iterations": outcome.iterations(),
        "converged": outcome.converged,
        "log_likelihood": outcome.log_likelihood(),
        "log_likelihood_history": outcome.history.iter().map(|r| r.log_likelihood).collect::<Vec<_>>(),
        "restart": outcome.restart,
        "restart_log_likelihoods": outcome.restart_log_likelihoods,
    });
    if !outcome.warnings.is_empty() {
        summary["warnings"] = json!(outcome.warning_messages());
    }
    if let Some(auto) = auto {
        summary["options"] = auto;
    }
    model.set_fitted(summary);
    model.save(out, overwrite(force))?;
    if !quiet {
        eprintln!(
            "{} after {} EM iterations: log-likelihood {:.4}; model written to {}",
            if outcome.converged {
                "converged"
            } else {
                "stopped at the iteration cap"
            },
            outcome.iterations(),
            outcome.log_likelihood(),
            out.display()
        );
    }
    Ok(())
}
