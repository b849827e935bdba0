//! Plots of a reinforcement run: learning curves (mean ± standard error over seeds, one line per variant:
//! the paper's Figs. 5 a/c/e, 6, 7 and 8a) and, for grid worlds, the learned options over the map
//! with an evaluation episode (Fig. 5 b/d/f).

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::DMatrix;
use optinf_framework::error::{Error, Result};
use optinf_framework::io::{Overwrite, read_text};
use optinf_framework::{Dataset, OptionModel};
use plotters::style::RGBColor;
use serde_json::Value;

use super::folder::RunFolder;
use super::report::Spread;
use crate::plots::{Frame, Panel, Series, draw, light, padded_range, palette};

/// variant → iteration → one value per seed.
type Curves = BTreeMap<String, BTreeMap<usize, Vec<f64>>>;

fn curves(folder: &RunFolder, metric: &str) -> Result<(Vec<String>, Curves)> {
    let path = folder.path("metrics.jsonl");
    let text = read_text(&path)?;
    let mut order = Vec::new();
    let mut out: Curves = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let v: Value = serde_json::from_str(line)
            .map_err(|e| Error::json(format!("{}: line {}", path.display(), i + 1), &e))?;
        if v["event"] != "rl_iteration" {
            continue;
        }
        let (Some(variant), Some(it), Some(x)) = (
            v["variant"].as_str(),
            v["iteration"].as_u64(),
            v["training"][metric].as_f64(),
        ) else {
            continue;
        };
        if !order.iter().any(|o| o == variant) {
            order.push(variant.to_string());
        }
        out.entry(variant.to_string())
            .or_default()
            .entry(it as usize)
            .or_default()
            .push(x);
    }
    Ok((order, out))
}

/// `plots/<metric>`: the training episodes' metric per iteration, mean ± standard error over
/// seeds.
pub fn learning_curves(folder: &RunFolder) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (metric, label) in [
        ("steps_to_goal", "steps to goal (training episodes)"),
        ("average_return", "average return (training episodes)"),
        (
            "average_reward",
            "average reward per step (training episodes)",
        ),
    ] {
        let (order, data) = curves(folder, metric)?;
        if data.is_empty() {
            continue;
        }
        let mut series = Vec::new();
        let mut all = Vec::new();
        for (i, variant) in order.iter().enumerate() {
            // (iteration, mean, standard error over seeds)
            let pts: Vec<(f64, f64, f64)> = data[variant]
                .iter()
                .map(|(it, v)| {
                    let s = Spread::of(v);
                    let se = super::comparison::standard_error(&s, v.len());
                    (*it as f64, s.mean, se)
                })
                .collect();
            let c = palette(i);
            let mean: Vec<(f64, f64)> = pts.iter().map(|(x, m, _)| (*x, *m)).collect();
            let lo: Vec<(f64, f64)> = pts.iter().map(|(x, m, se)| (*x, m - se)).collect();
            let hi: Vec<(f64, f64)> = pts.iter().map(|(x, m, se)| (*x, m + se)).collect();
            all.extend(lo.iter().chain(&hi).copied());
            for band in [lo, hi] {
                series.push(Series {
                    label: String::new(),
                    points: band,
                    color: light(c, 0.6),
                    markers: false,
                });
            }
            series.push(Series {
                label: variant.clone(),
                points: mean,
                color: c,
                markers: false,
            });
        }
        let panel = Panel {
            frame: Frame {
                title: format!("{label}: mean ± s.e. over seeds"),
                x_label: "iteration".into(),
                y_label: label.into(),
                x: padded_range(all.iter().map(|p| p.0)),
                y: padded_range(all.iter().map(|p| p.1)),
            },
            cells: Vec::new(),
            series,
        };
        files.extend(draw(
            &folder.path(&format!("plots/{metric}")),
            &[panel],
            (760, 480),
            Overwrite::Replace,
        )?);
    }
    Ok(files)
}

/// `plots/options-map`: for grid worlds, each free cell coloured by the most likely option to be
/// activated there (argmax of the activation), obstacles black, with one evaluation episode's
/// visited cells coloured by the active option.
pub fn grid_options(
    folder: &RunFolder,
    env_spec: &Value,
    registry: &optinf_framework::Registry,
) -> Result<Vec<PathBuf>> {
    let Some(kind) = env_spec.get("type").and_then(Value::as_str) else {
        return Ok(Vec::new());
    };
    let mut params = env_spec.clone();
    if let Value::Object(o) = &mut params {
        o.remove("type");
    }
    let Ok(world) = optinf_envs::GridWorld::from_kind(kind, &params, "environment") else {
        return Ok(Vec::new());
    };
    let summary: Value = serde_json::from_str(&read_text(&folder.path("summary.json"))?)
        .map_err(|e| Error::json("summary.json", &e))?;
    let variant = summary["variants"][0]["variant"]
        .as_str()
        .unwrap_or("main")
        .to_string();
    let seed = summary["jobs"]
        .as_array()
        .and_then(|j| j.iter().find(|j| j["variant"] == variant.as_str()))
        .and_then(|j| j["seed"].as_u64())
        .unwrap_or(0);
    let model = OptionModel::load(
        folder.path(&format!("models/{variant}/seed-{seed}.json")),
        registry,
    )?;
    let map = world.map();
    let (rows, cols) = (map.rows(), map.cols());
    let n = map.cells();
    let states = DMatrix::from_fn(n, 1, |i, _| i as f64);
    let features = model.features(&states)?;
    let act = model.activation();
    let log_eta = act.component.log_probs(features.get(act.node))?;
    let k = model.options();
    let xy = |cell: usize| {
        let (r, c) = map.position(cell);
        (c as f64 + 0.5, (rows - r) as f64 - 0.5)
    };
    let mut cells = Vec::with_capacity(n);
    for cell in 0..n {
        let (r, c) = map.position(cell);
        let (x0, y0) = (c as f64, (rows - r - 1) as f64);
        let colour = if map.is_blocked(cell) {
            RGBColor(40, 40, 40)
        } else {
            let best = (0..k).fold(0, |b, o| {
                if log_eta[(cell, o)] > log_eta[(cell, b)] {
                    o
                } else {
                    b
                }
            });
            light(palette(best), 0.6)
        };
        cells.push((x0, x0 + 1.0, y0, y0 + 1.0, colour));
    }
    let mut series: Vec<Series> = Vec::new();
    let rollouts = folder.path(&format!("rollouts/{variant}/seed-{seed}.json"));
    if rollouts.exists() {
        let d = Dataset::read(&rollouts)?;
        if let Some(t) = d.trajectories().first()
            && let Some(lat) = t.latent()
        {
            for o in 0..k {
                let pts: Vec<(f64, f64)> = (0..t.len())
                    .filter(|i| lat.options[*i] == o)
                    .map(|i| xy(t.states()[(i, 0)] as usize))
                    .collect();
                series.push(Series {
                    label: format!("option {} active", o + 1),
                    points: pts,
                    color: palette(o),
                    markers: true,
                });
            }
        }
    }
    series.push(Series {
        label: "start".into(),
        points: vec![xy(map.start())],
        color: RGBColor(0, 0, 0),
        markers: true,
    });
    series.push(Series {
        label: "goal".into(),
        points: vec![xy(map.goal())],
        color: RGBColor(220, 0, 0),
        markers: true,
    });
    let panel = Panel {
        frame: Frame {
            title: format!(
                "options over the map ({variant}, seed {seed}): cell colour = most likely activated option"
            ),
            x_label: "column".into(),
            y_label: "row (from the bottom)".into(),
            x: (0.0, cols as f64),
            y: (0.0, rows as f64),
        },
        cells,
        series,
    };
    draw(
        &folder.path("plots/options-map"),
        &[panel],
        (640, 640),
        Overwrite::Replace,
    )
}

/// Per method (in order of appearance): every seed's steps to goal.
type MethodRuns = Vec<(String, Vec<Vec<usize>>)>;

/// `plots/compare-<map>` and `plots/compare-<map>-steps`: steps to goal (the mean of a
/// 10-episode window, log10 scale), mean ± standard error over seeds, one line per method,
/// against episodes (Fig. 5 a, c, e) and against the environment steps used so far.
pub fn comparison_curves(folder: &RunFolder) -> Result<Vec<PathBuf>> {
    let path = folder.path("metrics.jsonl");
    let text = read_text(&path)?;
    let mut data: BTreeMap<String, MethodRuns> = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let v: Value = serde_json::from_str(line)
            .map_err(|e| Error::json(format!("{}: line {}", path.display(), i + 1), &e))?;
        if v["event"] != "episodes" {
            continue;
        }
        let (Some(variant), Some(method), Some(steps)) = (
            v["variant"].as_str(),
            v["method"].as_str(),
            v["steps_to_goal"].as_array(),
        ) else {
            continue;
        };
        let steps: Vec<usize> = steps
            .iter()
            .filter_map(Value::as_u64)
            .map(|s| s as usize)
            .collect();
        let methods = data.entry(variant.to_string()).or_default();
        match methods.iter_mut().find(|(m, _)| m == method) {
            Some((_, runs)) => runs.push(steps),
            None => methods.push((method.to_string(), vec![steps])),
        }
    }
    let mut files = Vec::new();
    for (variant, methods) in data {
        for against_steps in [false, true] {
            let panel = comparison_panel(&variant, &methods, against_steps);
            let name = if against_steps {
                format!("plots/compare-{variant}-steps")
            } else {
                format!("plots/compare-{variant}")
            };
            files.extend(draw(
                &folder.path(&name),
                &[panel],
                (800, 500),
                Overwrite::Replace,
            )?);
        }
    }
    Ok(files)
}

/// Points per curve against environment steps.
const STEP_POINTS: usize = 200;

fn comparison_panel(variant: &str, methods: &MethodRuns, against_steps: bool) -> Panel {
    use super::comparison::{WINDOW, window_mean, window_mean_at_step};
    let mut series = Vec::new();
    let mut all = Vec::new();
    for (i, (method, runs)) in methods.iter().enumerate() {
        // The x values, each with every seed's window mean there.
        let xs: Vec<(f64, Vec<f64>)> = if against_steps {
            let total = runs
                .iter()
                .map(|r| r.iter().sum::<usize>())
                .min()
                .unwrap_or(0);
            (1..=STEP_POINTS)
                .map(|k| {
                    let x = (k * total) as f64 / STEP_POINTS as f64;
                    (x, runs.iter().map(|r| window_mean_at_step(r, x)).collect())
                })
                .collect()
        } else {
            let n = runs.iter().map(Vec::len).min().unwrap_or(0);
            (WINDOW..=n)
                .map(|e| (e as f64, runs.iter().map(|r| window_mean(r, e)).collect()))
                .collect()
        };
        let c = palette(i);
        let mut mean = Vec::new();
        let mut lo = Vec::new();
        let mut hi = Vec::new();
        for (x, vals) in xs {
            let s = Spread::of(&vals);
            let se = super::comparison::standard_error(&s, vals.len());
            mean.push((x, s.mean.max(1.0).log10()));
            lo.push((x, (s.mean - se).max(0.5 * s.mean).max(1.0).log10()));
            hi.push((x, (s.mean + se).max(1.0).log10()));
        }
        all.extend(lo.iter().chain(&hi).copied());
        for band in [lo, hi] {
            series.push(Series {
                label: String::new(),
                points: band,
                color: light(c, 0.65),
                markers: false,
            });
        }
        series.push(Series {
            label: method.clone(),
            points: mean,
            color: c,
            markers: false,
        });
    }
    Panel {
        frame: Frame {
            title: format!(
                "{variant}: steps to goal (mean of 10 episodes; mean ± s.e. over seeds)"
            ),
            x_label: if against_steps {
                "environment steps".into()
            } else {
                "episode".into()
            },
            y_label: "log10 steps to goal".into(),
            x: padded_range(all.iter().map(|p| p.0)),
            y: padded_range(all.iter().map(|p| p.1)),
        },
        cells: Vec::new(),
        series,
    }
}
