//! The host-side wrapper of a plugin's weighter: [`Weighter`] over the foreign object. During a
//! `weights` call the plugin reads the host's model through callbacks ([`HostModel`]): the
//! features of a node, and the option posteriors of the batch being weighted.

#![allow(unsafe_code)]

use std::ffi::c_void;
use std::panic::{AssertUnwindSafe, catch_unwind};

use nalgebra::DMatrix;
use rand::{Rng, RngExt};
use serde_json::{Value, json};

use crate::data::Dataset;
use crate::error::Result;
use crate::plugin::abi::{self, Args, HostModel, Mat, Output, Str, method};
use crate::plugin::buffers::{mat_arg, put_floats, put_text, release, str_arg};
use crate::plugin::wire::weights_from_json;
use crate::weighter::{ModelView, RlWeights, Weighter};

use super::foreign::Foreign;

/// A plugin's weighter.
#[derive(Debug)]
pub struct ForeignWeighter(pub(super) Foreign);

/// The host's model and batch behind the callbacks of one `weights` call.
struct HostCtx<'a> {
    model: &'a dyn ModelView,
    batch: &'a Dataset,
}

/// Runs the body `f` of a host callback: its matrix goes into `out` with [`abi::STATUS_OK`], its
/// error message with [`abi::STATUS_ERROR`], and a panic, caught, with [`abi::STATUS_PANIC`].
fn host_guard(
    out: *mut Output,
    f: impl FnOnce() -> std::result::Result<(Vec<f64>, usize, usize), String>,
) -> u32 {
    let result = catch_unwind(AssertUnwindSafe(f));
    if out.is_null() {
        return abi::STATUS_ERROR;
    }
    // SAFETY: `out` is the plugin's valid `Output`; the host fills it and frees it in `host_free`.
    let out = unsafe { &mut *out };
    match result {
        Ok(Ok((v, r, c))) => {
            put_floats(out, v, r, c);
            abi::STATUS_OK
        }
        Ok(Err(m)) => {
            put_text(out, m);
            abi::STATUS_ERROR
        }
        Err(_) => {
            put_text(out, "the host panicked".into());
            abi::STATUS_PANIC
        }
    }
}

unsafe extern "C" fn host_node_features(
    ctx: *const c_void,
    node: Str,
    states: Mat,
    out: *mut Output,
) -> u32 {
    host_guard(out, || {
        // SAFETY: `ctx` is the `HostCtx` of the running `weights` call; the arguments are valid
        // during the callback.
        let h = unsafe { &*(ctx as *const HostCtx<'_>) };
        let (node, states) = unsafe { (str_arg(node)?, mat_arg(states)) };
        let m = h
            .model
            .node_features(node, &states, "plugin weighter")
            .map_err(|e| e.to_string())?;
        Ok((m.as_slice().to_vec(), m.nrows(), m.ncols()))
    })
}

unsafe extern "C" fn host_option_posteriors(ctx: *const c_void, out: *mut Output) -> u32 {
    host_guard(out, || {
        // SAFETY: as above.
        let h = unsafe { &*(ctx as *const HostCtx<'_>) };
        let ps = h
            .model
            .option_posteriors(h.batch)
            .map_err(|e| e.to_string())?;
        let k = h.model.options();
        let n: usize = ps.iter().map(|p| p.nrows()).sum();
        let mut all = DMatrix::zeros(n, k);
        let mut row = 0;
        for p in &ps {
            all.rows_mut(row, p.nrows()).copy_from(p);
            row += p.nrows();
        }
        Ok((all.as_slice().to_vec(), n, k))
    })
}

unsafe extern "C" fn host_free(out: *mut Output) {
    // SAFETY: `out` was filled by this host.
    unsafe { release(out) }
}

impl Weighter for ForeignWeighter {
    fn kind(&self) -> &str {
        &self.0.kind
    }
    fn weights(
        &mut self,
        batch: &Dataset,
        model: &dyn ModelView,
        rng: &mut dyn Rng,
    ) -> Result<RlWeights> {
        let request = json!({
            "batch": batch.to_json_string(),
            "options": model.options(),
            "observation_space": model.observation_space(),
            "action_space": model.action_space(),
        })
        .to_string();
        let ctx = HostCtx { model, batch };
        let host = HostModel {
            ctx: &ctx as *const HostCtx<'_> as *const c_void,
            node_features: host_node_features,
            option_posteriors: host_option_posteriors,
            free: host_free,
        };
        let args = Args {
            text: Str::of(&request),
            seed: rng.random(),
            host: &host,
            ..Args::empty()
        };
        let r = self.0.call_mut(method::WEIGHTS, &args, "weights")?;
        let v: Value = serde_json::from_str(&r.text)
            .map_err(|e| self.0.bad("weights", format!("text that is not JSON: {e}")))?;
        let w = weights_from_json(&v).ok_or_else(|| {
            self.0.bad(
                "weights",
                "weights that are not {\"log_weights\": [[...]], ...}".into(),
            )
        })?;
        w.check(
            batch,
            &format!("plugin `{}`, {}", self.0.plugin, self.0.kind),
        )?;
        Ok(w)
    }
    fn to_spec(&self) -> Value {
        self.0.to_spec()
    }
}
