//! The plot of an imitation run whose number of options was chosen automatically
//! (`docs/algorithms.md#option-selection`): each criterion against K, one line per seed, from
//! the table each fitted model records (`"fitted": {"options": {"report": {"candidates": …}}}`).

use std::collections::BTreeMap;
use std::path::PathBuf;

use optinf_framework::error::{Error, Result};
use optinf_framework::io::{Overwrite, read_text};
use serde_json::Value;

use super::folder::RunFolder;
use crate::plots::{Frame, Panel, Series, draw, padded_range, palette};

/// One candidate: (K, BIC, held-out log-likelihood).
type Row = (f64, f64, Option<f64>);

/// Which value of a candidate a panel plots.
type Pick<'a> = &'a dyn Fn(&Row) -> Option<f64>;

/// Per variant, per seed: the candidates.
type Tables = BTreeMap<String, BTreeMap<u64, Vec<Row>>>;

/// The candidate tables of the models in `models/<variant>/seed-<n>.json`.
fn tables(folder: &RunFolder) -> Result<Tables> {
    let mut out: Tables = BTreeMap::new();
    let Ok(variants) = std::fs::read_dir(folder.path("models")) else {
        return Ok(out);
    };
    let mut variants: Vec<PathBuf> = variants.filter_map(|e| e.ok().map(|e| e.path())).collect();
    variants.sort();
    for dir in variants.iter().filter(|p| p.is_dir()) {
        let variant = dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let Ok(files) = std::fs::read_dir(dir) else {
            continue;
        };
        for file in files.filter_map(|e| e.ok().map(|e| e.path())) {
            let text = read_text(&file)?;
            let v: Value = serde_json::from_str(&text)
                .map_err(|e| Error::json(file.display().to_string(), &e))?;
            let (Some(seed), Some(candidates)) = (
                v["fitted"]["seed"].as_u64(),
                v["fitted"]["options"]["report"]["candidates"].as_array(),
            ) else {
                continue;
            };
            let rows = candidates
                .iter()
                .filter_map(|c| {
                    Some((
                        c["options"].as_f64()?,
                        c["bic"].as_f64()?,
                        c["held_out"].as_f64(),
                    ))
                })
                .collect();
            out.entry(variant.clone()).or_default().insert(seed, rows);
        }
    }
    Ok(out)
}

/// `plots/criterion-<variant>`: the BIC and the held-out log-likelihood against K, one line per
/// seed, for every variant whose models chose K by selection.
pub fn criterion(folder: &RunFolder) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (variant, seeds) in tables(folder)? {
        let panel = |title: &str, y_label: &str, pick: Pick<'_>| {
            let series: Vec<Series> = seeds
                .iter()
                .enumerate()
                .map(|(i, (seed, rows))| Series {
                    label: if seeds.len() <= 10 {
                        format!("seed {seed}")
                    } else {
                        String::new()
                    },
                    points: rows.iter().filter_map(|r| Some((r.0, pick(r)?))).collect(),
                    color: palette(i),
                    markers: false,
                })
                .collect();
            let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.points.clone()).collect();
            Panel {
                frame: Frame {
                    title: format!("{title} ({variant})"),
                    x_label: "options K".into(),
                    y_label: y_label.into(),
                    x: padded_range(all.iter().map(|p| p.0)),
                    y: padded_range(all.iter().map(|p| p.1)),
                },
                cells: Vec::new(),
                series,
            }
        };
        let bic = panel("BIC (lower is better)", "BIC", &|r| Some(r.1));
        let held_out = panel(
            "held-out log-likelihood (higher is better)",
            "log p(held-out τ)",
            &|r| r.2,
        );
        files.extend(draw(
            &folder.path(&format!("plots/criterion-{variant}")),
            &[bic, held_out],
            (720, 480),
            Overwrite::Replace,
        )?);
    }
    Ok(files)
}
