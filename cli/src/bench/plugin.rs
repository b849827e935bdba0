//! The plugin overhead: the same EM iteration with a built-in sub-policy and with the
//! linear-Gaussian sub-policy of the test plugin (`tests/plugins/linear-gaussian`), whose calls
//! cross the plugin boundary.

use std::path::PathBuf;

use optinf_framework::error::Result;
use serde_json::json;

use super::em::em_iteration;
use super::{BenchOptions, Figure, Sink};

/// The plugin library: `--plugin-lib`, or the test plugin next to this program if it is there.
fn plugin_path(opts: &BenchOptions) -> Option<PathBuf> {
    if let Some(p) = &opts.plugin {
        return Some(p.clone());
    }
    let exe = std::env::current_exe().ok()?;
    let file = format!(
        "{}optinf_test_plugin_linear_gaussian{}",
        std::env::consts::DLL_PREFIX,
        std::env::consts::DLL_SUFFIX
    );
    let p = exe.parent()?.join(file);
    p.exists().then_some(p)
}

/// `plugin_overhead/{5,50}ep`: the EM iteration with the built-in linear-Gaussian sub-policy
/// and with the same kind from the test plugin, three interleaved rounds each; the figure's
/// median is the plugin's best round, its extras the two best rounds and their ratio. Skipped,
/// with a note, when the plugin is not built.
pub(super) fn figures(opts: &BenchOptions, sink: &mut Sink<'_>) -> Result<()> {
    if !opts.wants("plugin_overhead") {
        return Ok(());
    }
    let Some(lib) = plugin_path(opts) else {
        eprintln!(
            "plugin_overhead: skipped; build the plugin first (cargo build --release -p optinf-test-plugin-linear-gaussian) or pass --plugin-lib"
        );
        return Ok(());
    };
    let registry = optinf::registry_with_plugins(&[lib])?;
    for episodes in [5usize, 50] {
        let reps = if opts.quick { 5 } else { 31 };
        // Interleave the two so that machine noise hits both alike.
        let mut built_in = Vec::new();
        let mut plugin = Vec::new();
        for round in 0..3 {
            built_in.push(em_iteration(
                &registry,
                &format!("plugin_overhead/builtin/{episodes}ep/{round}"),
                "linear_gaussian",
                episodes,
                reps,
            )?);
            plugin.push(em_iteration(
                &registry,
                &format!("plugin_overhead/plugin/{episodes}ep/{round}"),
                "lg/linear_gaussian",
                episodes,
                reps,
            )?);
        }
        let best = |v: &[Figure]| v.iter().map(|f| f.median_s).fold(f64::INFINITY, f64::min);
        let (b, p) = (best(&built_in), best(&plugin));
        let mut f = built_in.swap_remove(0);
        f.name = format!("plugin_overhead/{episodes}ep");
        f.median_s = p;
        f.extra.insert("builtin_median_s".into(), json!(b));
        f.extra.insert("plugin_median_s".into(), json!(p));
        f.extra
            .insert("ratio_plugin_to_builtin".into(), json!(p / b));
        sink.push(f);
    }
    Ok(())
}
