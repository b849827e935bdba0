//! The plots of an imitation run: the log-likelihood per EM iteration for each seed (Fig. 3b) and,
//! for the pendulum, the learned policy over the (θ, θ̇) plane coloured by the most likely option
//! with the demonstrations and rollouts overlaid (Fig. 3a), each option's termination probability
//! over the plane (Fig. 4), and one rollout's angle over time coloured by the active option
//! (Fig. 9a).

use std::collections::BTreeMap;
use std::path::PathBuf;

use nalgebra::DMatrix;
use optinf_framework::error::{Error, Result};
use optinf_framework::io::{Overwrite, read_text};
use optinf_framework::{Dataset, OptionModel};
use plotters::style::RGBColor;
use serde_json::Value;

use super::folder::RunFolder;
use crate::plots::{Frame, Panel, Series, draw, light, padded_range, palette};

/// Per variant, per seed: (EM iteration, log-likelihood) points.
type Histories = BTreeMap<String, BTreeMap<u64, Vec<(f64, f64)>>>;

/// The EM iterations in `metrics.jsonl`.
fn histories(folder: &RunFolder) -> Result<Histories> {
    let path = folder.path("metrics.jsonl");
    let text = read_text(&path)?;
    let mut out: Histories = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        let v: Value = serde_json::from_str(line)
            .map_err(|e| Error::json(format!("{}: line {}", path.display(), i + 1), &e))?;
        if v["event"] == "em_iteration" {
            let (Some(variant), Some(seed), Some(it), Some(ll)) = (
                v["variant"].as_str(),
                v["seed"].as_u64(),
                v["iteration"].as_f64(),
                v["log_likelihood"].as_f64(),
            ) else {
                continue;
            };
            out.entry(variant.to_string())
                .or_default()
                .entry(seed)
                .or_default()
                .push((it, ll));
        }
    }
    Ok(out)
}

/// `plots/loglik-<variant>`: log-likelihood per EM iteration, one line per seed (Fig. 3b).
pub fn loglik(folder: &RunFolder) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for (variant, seeds) in histories(folder)? {
        let all: Vec<(f64, f64)> = seeds.values().flatten().copied().collect();
        let series = seeds
            .iter()
            .enumerate()
            .map(|(i, (seed, pts))| Series {
                label: if seeds.len() <= 10 {
                    format!("seed {seed}")
                } else {
                    String::new()
                },
                points: pts.clone(),
                color: palette(i),
                markers: false,
            })
            .collect();
        let panel = Panel {
            frame: Frame {
                title: format!("log-likelihood of the demonstrations ({variant})"),
                x_label: "EM iteration".into(),
                y_label: "log p(τ)".into(),
                x: padded_range(all.iter().map(|p| p.0)),
                y: padded_range(all.iter().map(|p| p.1)),
            },
            cells: Vec::new(),
            series,
        };
        files.extend(draw(
            &folder.path(&format!("plots/loglik-{variant}")),
            &[panel],
            (720, 480),
            Overwrite::Replace,
        )?);
    }
    Ok(files)
}

fn theta_omega(row: &[f64]) -> (f64, f64) {
    (row[0].atan2(row[1]), row[2])
}

fn points(data: &Dataset) -> Vec<(f64, f64)> {
    data.trajectories()
        .iter()
        .flat_map(|t| {
            (0..t.len()).map(move |i| {
                theta_omega(&[t.states()[(i, 0)], t.states()[(i, 1)], t.states()[(i, 2)]])
            })
        })
        .collect()
}

/// A colour from white (0) to dark blue (1).
fn ramp(p: f64) -> RGBColor {
    let p = p.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * p).round() as u8;
    RGBColor(lerp(255.0, 8.0), lerp(247.0, 48.0), lerp(220.0, 107.0))
}

/// The pendulum plots of the first variant and first seed of a run.
pub fn pendulum(folder: &RunFolder, registry: &optinf_framework::Registry) -> Result<Vec<PathBuf>> {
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
    let demos_path = folder.path(&format!("data/seed-{seed}.json"));
    let demos = if demos_path.exists() {
        Some(Dataset::read(&demos_path)?)
    } else {
        None
    };
    let rollouts_path = folder.path(&format!("rollouts/{variant}/seed-{seed}.json"));
    let rollouts = if rollouts_path.exists() {
        Some(Dataset::read(&rollouts_path)?)
    } else {
        None
    };
    let k = model.options();

    let demo_pts = demos.as_ref().map(points).unwrap_or_default();
    let roll_pts = rollouts.as_ref().map(points).unwrap_or_default();
    let w_max = demo_pts
        .iter()
        .chain(&roll_pts)
        .map(|p| p.1.abs())
        .fold(1.0, f64::max)
        .min(16.0)
        * 1.1;
    let (nx, ny) = (120usize, 120usize);
    let (x0, x1, y0, y1) = (-std::f64::consts::PI, std::f64::consts::PI, -w_max, w_max);
    let (dx, dy) = ((x1 - x0) / nx as f64, (y1 - y0) / ny as f64);
    let mut states = DMatrix::zeros(nx * ny, 3);
    for i in 0..nx {
        for j in 0..ny {
            let (th, om) = (x0 + (i as f64 + 0.5) * dx, y0 + (j as f64 + 0.5) * dy);
            let r = i * ny + j;
            states[(r, 0)] = th.sin();
            states[(r, 1)] = th.cos();
            states[(r, 2)] = om;
        }
    }
    let features = model.features(&states)?;
    let act = model.activation();
    let log_eta = act.component.log_probs(features.get(act.node))?;
    let cell = |r: usize| {
        let (i, j) = (r / ny, r % ny);
        (
            x0 + i as f64 * dx,
            x0 + (i + 1) as f64 * dx,
            y0 + j as f64 * dy,
            y0 + (j + 1) as f64 * dy,
        )
    };
    let frame = |title: String| Frame {
        title,
        x_label: "θ (rad, 0 = upright)".into(),
        y_label: "θ̇ (rad/s)".into(),
        x: (x0, x1),
        y: (y0, y1),
    };
    let mut policy_cells = Vec::with_capacity(nx * ny);
    for r in 0..nx * ny {
        let best = (0..k).fold(0, |b, o| {
            if log_eta[(r, o)] > log_eta[(r, b)] {
                o
            } else {
                b
            }
        });
        let (a, b, c, d) = cell(r);
        policy_cells.push((a, b, c, d, light(palette(best), 0.55)));
    }
    let mut series: Vec<Series> = (0..k)
        .map(|o| Series {
            label: format!("option {} (activation argmax)", o + 1),
            points: Vec::new(),
            color: light(palette(o), 0.55),
            markers: true,
        })
        .collect();
    if !demo_pts.is_empty() {
        series.push(Series {
            label: "demonstrations".into(),
            points: demo_pts,
            color: RGBColor(200, 0, 0),
            markers: true,
        });
    }
    if !roll_pts.is_empty() {
        series.push(Series {
            label: "rollouts of the learned policy".into(),
            points: roll_pts,
            color: RGBColor(0, 0, 160),
            markers: true,
        });
    }
    let mut files = draw(
        &folder.path("plots/policy"),
        &[Panel {
            frame: frame(format!("learned policy, {variant}, seed {seed}")),
            cells: policy_cells,
            series,
        }],
        (720, 560),
        Overwrite::Replace,
    )?;

    let mut panels = Vec::with_capacity(k);
    for o in 0..k {
        let t = &model.terminations()[o];
        let beta = t.component.prob_terminate(features.get(t.node))?;
        let cells = (0..nx * ny)
            .map(|r| {
                let (a, b, c, d) = cell(r);
                (a, b, c, d, ramp(beta[r]))
            })
            .collect();
        panels.push(Panel {
            frame: frame(format!(
                "termination of option {} (white 0 → blue 1)",
                o + 1
            )),
            cells,
            series: Vec::new(),
        });
    }
    files.extend(draw(
        &folder.path("plots/terminations"),
        &panels,
        (480, 420),
        Overwrite::Replace,
    )?);

    if let Some(r) = rollouts.as_ref().and_then(|d| d.trajectories().first())
        && let Some(lat) = r.latent()
    {
        let angle: Vec<f64> = (0..r.len())
            .map(|i| theta_omega(&[r.states()[(i, 0)], r.states()[(i, 1)], r.states()[(i, 2)]]).0)
            .collect();
        // A segment that crosses θ = ±π (the wrap) is not drawn.
        let mut series: Vec<Series> = (1..r.len())
            .filter(|i| (angle[*i] - angle[i - 1]).abs() < std::f64::consts::PI)
            .map(|i| Series {
                label: String::new(),
                points: vec![((i - 1) as f64, angle[i - 1]), (i as f64, angle[i])],
                color: palette(lat.options[i]),
                markers: false,
            })
            .collect();
        for o in 0..k {
            series.push(Series {
                label: format!("option {}", o + 1),
                points: Vec::new(),
                color: palette(o),
                markers: false,
            });
        }
        files.extend(draw(
            &folder.path("plots/rollout"),
            &[Panel {
                frame: Frame {
                    title: format!(
                        "one rollout coloured by the active option ({variant}, seed {seed})"
                    ),
                    x_label: "control step".into(),
                    y_label: "θ (rad, 0 = upright)".into(),
                    x: (0.0, r.len() as f64),
                    y: (-3.3, 3.3),
                },
                cells: Vec::new(),
                series,
            }],
            (720, 420),
            Overwrite::Replace,
        )?);
    }
    Ok(files)
}
