//! A foreign object as the host holds it: the plugin's table and the object's handle, the one
//! place where the host calls into a plugin, and the checks on what comes back. The wrappers in
//! the sibling modules implement the ordinary traits over it.

#![allow(unsafe_code)]

use std::ffi::c_void;
use std::fmt;
use std::ptr::NonNull;
use std::sync::Arc;

use nalgebra::DMatrix;
use rand::{Rng, RngExt};
use serde::Serialize;
use serde_json::Value;

use crate::component::FitReport;
use crate::error::{Error, PluginError, Result};
use crate::registry::Params;
use crate::space::Space;

use crate::plugin::abi::{self, Args, Floats, Output, PluginApi, Str, method};
use crate::plugin::buffers::{Reply, take};
use crate::plugin::wire::report_from_json;

/// [`PluginError::Panic`] for a call that returned [`abi::STATUS_PANIC`], else
/// [`PluginError::Call`], naming the plugin, the kind and the method.
fn call_failed(status: u32, plugin: &str, kind: &str, method: &str, message: String) -> Error {
    let (plugin, kind, method) = (plugin.to_string(), kind.to_string(), method.to_string());
    if status == abi::STATUS_PANIC {
        PluginError::Panic {
            plugin,
            kind,
            method,
            message,
        }
        .into()
    } else {
        PluginError::Call {
            plugin,
            kind,
            method,
            message,
        }
        .into()
    }
}

/// What a factory needs to create one foreign object.
#[derive(Clone)]
pub(super) struct ForeignSpec {
    /// The plugin's entry table.
    pub(super) api: &'static PluginApi,
    /// The plugin's name.
    pub(super) plugin: Arc<str>,
    /// The family number.
    pub(super) family: u32,
    /// The kind without the namespace, as the plugin knows it.
    pub(super) local: String,
    /// The kind, namespaced.
    pub(super) kind: String,
}

impl ForeignSpec {
    /// Has the plugin build the object from `params` in the context `ctx` (sent as JSON).
    pub(super) fn create(&self, params: &Params<'_>, ctx: &impl Serialize) -> Result<Foreign> {
        let params = params.json();
        let params = if params.is_null() {
            "{}".to_string()
        } else {
            params.to_string()
        };
        let ctx = serde_json::to_value(ctx).unwrap_or(Value::Null).to_string();
        let mut handle: *mut c_void = std::ptr::null_mut();
        let mut out = Output::empty();
        // SAFETY: the table follows the ABI; the strings live through the call; `out` is filled
        // by the plugin and freed by it below.
        let status = unsafe {
            (self.api.create)(
                self.api.ctx,
                self.family,
                Str::of(&self.local),
                Str::of(&params),
                Str::of(&ctx),
                &mut handle,
                &mut out,
            )
        };
        // SAFETY: as above.
        let message = unsafe { take(&mut out, self.api.free) }.text;
        let failed =
            |status, message| call_failed(status, &self.plugin, &self.kind, "create", message);
        if status != abi::STATUS_OK {
            return Err(failed(status, message));
        }
        let handle = NonNull::new(handle)
            .ok_or_else(|| failed(abi::STATUS_ERROR, "it returned no object".into()))?;
        let object = Foreign {
            family: self.family,
            api: self.api,
            handle,
            plugin: self.plugin.clone(),
            kind: self.kind.clone(),
        };
        if object.is_parametric() {
            object.check_parameters("create")?;
        }
        Ok(object)
    }
}

/// A foreign object: the plugin's table, the handle, and names for error messages.
pub(super) struct Foreign {
    family: u32,
    api: &'static PluginApi,
    handle: NonNull<c_void>,
    /// The plugin's name.
    pub(super) plugin: Arc<str>,
    /// The kind, namespaced.
    pub(super) kind: String,
}

// SAFETY: the object behind the handle is a plugin-side `Box<dyn Trait>` whose trait requires
// `Send` (and `Sync` for components); the host calls reading methods through `&self` and
// mutating ones through `&mut self`, exactly as Rust would for the object itself.
unsafe impl Send for Foreign {}
// SAFETY: as above.
unsafe impl Sync for Foreign {}

impl fmt::Debug for Foreign {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Foreign({} from plugin `{}`)", self.kind, self.plugin)
    }
}

impl Drop for Foreign {
    fn drop(&mut self) {
        // SAFETY: the handle came from the plugin's `create` and is destroyed once.
        unsafe { (self.api.destroy)(self.handle.as_ptr()) };
    }
}

impl Foreign {
    /// Calls method `m` (`what` names it in errors). Reading methods reach here through
    /// [`Foreign::call`], which holds `&self`, and mutating ones through [`Foreign::call_mut`],
    /// which holds `&mut self`.
    fn raw_call(&self, m: u32, args: &Args, what: &str) -> Result<Reply> {
        let mut out = Output::empty();
        // SAFETY: the handle is live, `args` borrows buffers that outlive the call, and `out` is
        // filled by the plugin and freed by it below. Mutating methods reach here only through
        // `call_mut`, which holds `&mut self`.
        let status = unsafe { (self.api.call)(self.handle.as_ptr(), m, args, &mut out) };
        // SAFETY: the plugin filled `out` per the ABI; its own `free` releases it.
        let reply = unsafe { take(&mut out, self.api.free) };
        match status {
            abi::STATUS_OK => Ok(reply),
            status => Err(call_failed(
                status,
                &self.plugin,
                &self.kind,
                what,
                reply.text,
            )),
        }
    }

    pub(super) fn call(&self, m: u32, args: &Args, what: &str) -> Result<Reply> {
        self.raw_call(m, args, what)
    }

    pub(super) fn call_mut(&mut self, m: u32, args: &Args, what: &str) -> Result<Reply> {
        self.raw_call(m, args, what)
    }

    pub(super) fn bad(&self, what: &str, message: String) -> Error {
        PluginError::BadOutput {
            plugin: self.plugin.to_string(),
            kind: self.kind.clone(),
            method: what.to_string(),
            message,
        }
        .into()
    }

    pub(super) fn scalar(&self, m: u32, what: &str) -> usize {
        self.call(m, &Args::empty(), what)
            .map_or(0, |r| r.scalar.max(0.0) as usize)
    }

    pub(super) fn json(&self, m: u32, what: &str) -> Result<Value> {
        let r = self.call(m, &Args::empty(), what)?;
        serde_json::from_str(&r.text)
            .map_err(|e| self.bad(what, format!("text that is not JSON: {e}")))
    }

    pub(super) fn space(&self, m: u32, what: &str) -> Space {
        self.json(m, what)
            .ok()
            .and_then(|v| serde_json::from_value(v).ok())
            .unwrap_or_else(|| Space::unbounded(1))
    }

    /// A matrix reply of the expected shape with no NaN (and, unless `allow_neg_inf`, no
    /// infinity).
    pub(super) fn matrix(
        &self,
        r: Reply,
        rows: usize,
        cols: Option<usize>,
        what: &str,
        allow_neg_inf: bool,
    ) -> Result<DMatrix<f64>> {
        if r.rows != rows || cols.is_some_and(|c| c != r.cols) || r.floats.len() != r.rows * r.cols
        {
            return Err(self.bad(
                what,
                format!(
                    "a {}×{} result for {rows} rows{}",
                    r.rows,
                    r.cols,
                    cols.map_or(String::new(), |c| format!(" and {c} columns"))
                ),
            ));
        }
        if let Some(i) = r
            .floats
            .iter()
            .position(|v| v.is_nan() || (v.is_infinite() && !(allow_neg_inf && *v < 0.0)))
        {
            return Err(self.bad(what, format!("{} at row {}", r.floats[i], i % rows.max(1))));
        }
        Ok(DMatrix::from_vec(r.rows, r.cols, r.floats))
    }

    pub(super) fn to_spec(&self) -> Value {
        self.json(method::TO_SPEC, "to_spec").unwrap_or(Value::Null)
    }

    /// Whether the object is a learned component (activation, termination, sub-policy), whose
    /// parameters the host checks after every call that may change them.
    fn is_parametric(&self) -> bool {
        matches!(
            self.family,
            abi::family::ACTIVATION | abi::family::TERMINATION | abi::family::SUB_POLICY
        )
    }

    pub(super) fn parameters(&self) -> Vec<f64> {
        self.call(method::PARAMETERS, &Args::empty(), "parameters")
            .map(|r| r.floats)
            .unwrap_or_default()
    }

    /// Refuses parameters that are not all finite after `after` (the call that produced them),
    /// naming the plugin, the kind and that call. Every call that can change a component's
    /// parameters (`create`, `set_parameters`, `perturb`, `fit`) is followed by this check, so
    /// NaN or ∞ never reaches damping, a saved model or the next E-step.
    fn check_parameters(&self, after: &str) -> Result<()> {
        let r = self.call(method::PARAMETERS, &Args::empty(), "parameters")?;
        match r.floats.iter().position(|v| !v.is_finite()) {
            None => Ok(()),
            Some(i) => Err(self.bad(
                after,
                format!(
                    "parameters() then gave parameter {i} = {} (of {}); a component's parameters must stay finite — check `{after}`",
                    r.floats[i],
                    r.floats.len()
                ),
            )),
        }
    }

    pub(super) fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
        let args = Args {
            floats: Floats::of(p),
            ..Args::empty()
        };
        self.call_mut(method::SET_PARAMETERS, &args, "set_parameters")?;
        self.check_parameters("set_parameters")
    }

    pub(super) fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let args = Args {
            seed: rng.random(),
            scalar: scale,
            ..Args::empty()
        };
        self.call_mut(method::PERTURB, &args, "perturb")?;
        self.check_parameters("perturb")
    }

    /// Calls the fit method `m`, reads the fit report it returns, and refuses a non-finite
    /// objective or non-finite parameters after it.
    pub(super) fn fit(&mut self, m: u32, args: &Args) -> Result<FitReport> {
        let r = self.call_mut(m, args, "fit")?;
        let v: Value = serde_json::from_str(&r.text)
            .map_err(|e| self.bad("fit", format!("a fit report that is not JSON: {e}")))?;
        let report = report_from_json(&v);
        if let Some(o) = report.objective.filter(|o| !o.is_finite()) {
            return Err(self.bad(
                "fit",
                format!("a fit report whose objective is {o}; report a finite objective or none"),
            ));
        }
        self.check_parameters("fit")?;
        Ok(report)
    }
}
