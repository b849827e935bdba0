//! The plugin side of the boundary: the `extern "C"` shims that [`export_plugin!`] points a
//! plugin's entry table at. They turn handles back into the plugin's ordinary trait objects,
//! decode the arguments, call the trait, encode the result, and catch every panic.
//!
//! [`export_plugin!`]: crate::export_plugin

#![allow(unsafe_code)]

use std::cell::{Cell, RefCell};
use std::ffi::{CString, c_char, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::{Once, OnceLock};

use nalgebra::DMatrix;
use serde_json::Value;

use crate::component::{
    Activation, ComponentContext, FeatureContext, FeatureMap, Parametric, SampleWeights, SubPolicy,
    Termination,
};
use crate::data::{Action, Dataset};
use crate::env::Environment;
use crate::error::{Error, Result};
use crate::registry::{EnvironmentContext, Params, WeighterContext};
use crate::rng::seeded;
use crate::space::Space;
use crate::weighter::{ModelView, Weighter};

use super::abi::{self, Args, HostModel, Mat, Output, PluginApi, Str, method};
use super::buffers::{Reply, floats_arg, mat_arg, put_floats, put_text, release, str_arg, take};
use super::declare::{Factory, PluginDeclaration};
use super::wire::{
    action_from_wire, action_to_wire, actions_from_wire, report_to_json, weights_to_json,
};

/// The plugin's state behind its entry table.
struct GuestCtx {
    declaration: PluginDeclaration,
    description: String,
}

/// An object created by the plugin, behind an opaque handle.
enum Object {
    FeatureMap(Box<dyn FeatureMap>),
    Activation(Box<dyn Activation>),
    Termination(Box<dyn Termination>),
    SubPolicy(Box<dyn SubPolicy>),
    Environment(Box<dyn Environment>),
    Weighter(Box<dyn Weighter>),
}

fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".into()
    }
}

thread_local! {
    /// True while this thread runs plugin code under [`caught`].
    static CATCHING: Cell<bool> = const { Cell::new(false) };
    /// Where the last caught panic happened.
    static PANIC_AT: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Runs `f`, catching a panic. A caught panic is reported to the host as an error (with its
/// message and place), so the panic hook does not also print it: that printout would be a
/// second, multi-line report of the same failure on the host's stderr. Panics outside `caught`
/// go to the hook that was installed before.
fn caught<R>(f: impl FnOnce() -> R) -> std::thread::Result<R> {
    static QUIET: Once = Once::new();
    QUIET.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if CATCHING.with(Cell::get) {
                let at = info
                    .location()
                    .map(|l| format!("{}:{}", l.file(), l.line()));
                PANIC_AT.with(|p| *p.borrow_mut() = at);
            } else {
                previous(info);
            }
        }));
    });
    let was = CATCHING.with(|c| c.replace(true));
    let result = catch_unwind(AssertUnwindSafe(f));
    CATCHING.with(|c| c.set(was));
    result
}

/// The message of a caught panic, with where it happened when known.
fn caught_message(payload: &(dyn std::any::Any + Send)) -> String {
    let message = panic_message(payload);
    match PANIC_AT.with(|p| p.borrow_mut().take()) {
        Some(at) => format!("{message} (at {at})"),
        None => message,
    }
}

/// Runs `f`, turning an error into [`abi::STATUS_ERROR`] and a panic into [`abi::STATUS_PANIC`],
/// with the message in `out`.
fn guard(out: *mut Output, f: impl FnOnce() -> std::result::Result<(), String>) -> u32 {
    match caught(f) {
        Ok(Ok(())) => abi::STATUS_OK,
        Ok(Err(msg)) => {
            if !out.is_null() {
                // SAFETY: `out` is a valid `Output` provided by the host.
                put_text(unsafe { &mut *out }, msg);
            }
            abi::STATUS_ERROR
        }
        Err(payload) => {
            if !out.is_null() {
                // SAFETY: as above.
                put_text(unsafe { &mut *out }, caught_message(payload.as_ref()));
            }
            abi::STATUS_PANIC
        }
    }
}

fn text<T: serde::Serialize>(out: &mut Output, value: &T) {
    put_text(out, serde_json::to_string(value).unwrap_or_default());
}

fn vector(out: &mut Output, v: Vec<f64>) {
    let n = v.len();
    put_floats(out, v, n, 1);
}

fn matrix(out: &mut Output, m: DMatrix<f64>) {
    let (r, c) = (m.nrows(), m.ncols());
    put_floats(out, m.as_slice().to_vec(), r, c);
}

fn err(e: Error) -> String {
    e.to_string()
}

fn put_action(out: &mut Output, a: Action) {
    let (values, flag) = action_to_wire(&a);
    vector(out, values);
    out.flag = flag;
}

fn parametric(obj: &Object) -> Option<&dyn Parametric> {
    match obj {
        Object::Activation(a) => Some(a.as_ref() as &dyn Parametric),
        Object::Termination(t) => Some(t.as_ref() as &dyn Parametric),
        Object::SubPolicy(s) => Some(s.as_ref() as &dyn Parametric),
        _ => None,
    }
}

fn parametric_mut(obj: &mut Object) -> Option<&mut dyn Parametric> {
    match obj {
        Object::Activation(a) => Some(a.as_mut() as &mut dyn Parametric),
        Object::Termination(t) => Some(t.as_mut() as &mut dyn Parametric),
        Object::SubPolicy(s) => Some(s.as_mut() as &mut dyn Parametric),
        _ => None,
    }
}

fn is_mutating(m: u32) -> bool {
    matches!(
        m,
        method::SET_PARAMETERS
            | method::PERTURB
            | method::FIT_ACTIVATION
            | method::FIT_TERMINATION
            | method::FIT_SUB_POLICY
            | method::RESET
            | method::STEP
            | method::WEIGHTS
    )
}

fn unsupported(m: u32) -> String {
    format!("method {m} does not apply to this object (a host and plugin of mismatched versions?)")
}

/// Methods that only read the object.
///
/// # Safety
/// The borrowed buffers in `args` must be valid.
unsafe fn dispatch_ref(
    obj: &Object,
    m: u32,
    args: &Args,
    out: &mut Output,
) -> std::result::Result<(), String> {
    // SAFETY: guaranteed by the caller for every borrowed argument below.
    let (mat, row) = unsafe { (mat_arg(args.mat), floats_arg(args.floats)) };
    match (obj, m) {
        (Object::FeatureMap(f), method::TO_SPEC) => text(out, &f.to_spec()),
        (Object::Environment(e), method::TO_SPEC) => text(out, &e.to_spec()),
        (Object::Weighter(w), method::TO_SPEC) => text(out, &w.to_spec()),
        (o, method::TO_SPEC) => text(
            out,
            &parametric(o).map(|p| p.to_spec()).unwrap_or(Value::Null),
        ),
        (o, method::PARAMETERS) => vector(
            out,
            parametric(o).ok_or_else(|| unsupported(m))?.parameters(),
        ),
        (Object::FeatureMap(f), method::INPUT_DIM) => out.scalar = f.input_dim() as f64,
        (Object::Activation(a), method::INPUT_DIM) => out.scalar = a.input_dim() as f64,
        (Object::Termination(t), method::INPUT_DIM) => out.scalar = t.input_dim() as f64,
        (Object::SubPolicy(s), method::INPUT_DIM) => out.scalar = s.input_dim() as f64,
        (Object::FeatureMap(f), method::OUTPUT_SPACE) => text(out, &f.output_space()),
        (Object::FeatureMap(f), method::TRANSFORM) => matrix(out, f.transform(&mat).map_err(err)?),
        (Object::Activation(a), method::OPTIONS) => out.scalar = a.options() as f64,
        (Object::Activation(a), method::LOG_PROBS) => matrix(out, a.log_probs(&mat).map_err(err)?),
        (Object::Termination(t), method::PROB_TERMINATE) => vector(
            out,
            t.prob_terminate(&mat).map_err(err)?.as_slice().to_vec(),
        ),
        (Object::SubPolicy(s), method::LOG_PROB) => {
            // SAFETY: as above.
            let actions = actions_from_wire(unsafe { mat_arg(args.mat2) }, args.flag)?;
            vector(
                out,
                s.log_prob(&mat, &actions).map_err(err)?.as_slice().to_vec(),
            )
        }
        (Object::SubPolicy(s), method::SAMPLE) => {
            let mut rng = seeded(args.seed, 0);
            put_action(out, s.sample(row, &mut rng).map_err(err)?)
        }
        (Object::SubPolicy(s), method::MEAN_ACTION) => {
            put_action(out, s.mean_action(row).map_err(err)?)
        }
        (Object::Environment(e), method::OBSERVATION_SPACE) => text(out, &e.observation_space()),
        (Object::Environment(e), method::ACTION_SPACE) => text(out, &e.action_space()),
        (Object::Environment(e), method::MAX_STEPS) => out.scalar = e.max_steps() as f64,
        _ => return Err(unsupported(m)),
    }
    Ok(())
}

/// Methods that change the object (the host holds it exclusively for these).
///
/// # Safety
/// The borrowed buffers in `args` must be valid; `args.host`, when used, must point to a valid
/// [`HostModel`].
unsafe fn dispatch_mut(
    obj: &mut Object,
    m: u32,
    args: &Args,
    out: &mut Output,
) -> std::result::Result<(), String> {
    // SAFETY: guaranteed by the caller for every borrowed argument below.
    let (mat, floats, floats2) = unsafe {
        (
            mat_arg(args.mat),
            floats_arg(args.floats),
            floats_arg(args.floats2),
        )
    };
    let mut rng = seeded(args.seed, 0);
    match (obj, m) {
        (o, method::SET_PARAMETERS) => parametric_mut(o)
            .ok_or_else(|| unsupported(m))?
            .set_parameters(floats)
            .map_err(err)?,
        (Object::Activation(a), method::PERTURB) => {
            a.perturb(&mut rng, args.scalar).map_err(err)?
        }
        (Object::Termination(t), method::PERTURB) => {
            t.perturb(&mut rng, args.scalar).map_err(err)?
        }
        (Object::SubPolicy(s), method::PERTURB) => s.perturb(&mut rng, args.scalar).map_err(err)?,
        (Object::Activation(a), method::FIT_ACTIVATION) => {
            // SAFETY: as above.
            let targets = unsafe { mat_arg(args.mat2) };
            let r = a
                .fit(
                    &mat,
                    &targets,
                    SampleWeights::with_mass(floats, args.scalar),
                )
                .map_err(err)?;
            text(out, &report_to_json(&r))
        }
        (Object::Termination(t), method::FIT_TERMINATION) => {
            let r = t
                .fit(&mat, floats2, SampleWeights::with_mass(floats, args.scalar))
                .map_err(err)?;
            text(out, &report_to_json(&r))
        }
        (Object::SubPolicy(s), method::FIT_SUB_POLICY) => {
            // SAFETY: as above.
            let actions = actions_from_wire(unsafe { mat_arg(args.mat2) }, args.flag)?;
            let r = s
                .fit(
                    &mat,
                    &actions,
                    SampleWeights::with_mass(floats, args.scalar),
                )
                .map_err(err)?;
            text(out, &report_to_json(&r))
        }
        (Object::Environment(e), method::RESET) => vector(out, e.reset(&mut rng).map_err(err)?),
        (Object::Environment(e), method::STEP) => {
            let a = action_from_wire(floats, args.flag)?;
            let s = e.step(&a, &mut rng).map_err(err)?;
            out.scalar = s.reward;
            out.flag = u32::from(s.terminated) | (u32::from(s.truncated) << 1);
            vector(out, s.observation);
        }
        (Object::Weighter(w), method::WEIGHTS) => {
            // SAFETY: as above.
            let request: Value = serde_json::from_str(unsafe { str_arg(args.text)? })
                .map_err(|e| format!("weights request: {e}"))?;
            let batch =
                Dataset::from_json_str(request["batch"].as_str().unwrap_or_default(), "batch")
                    .map_err(err)?;
            let proxy = ProxyModel::new(&request, args.host)?;
            let weights = w.weights(&batch, &proxy, &mut rng).map_err(err)?;
            text(out, &weights_to_json(&weights))
        }
        _ => return Err(unsupported(m)),
    }
    Ok(())
}

/// The host's model as a weighter inside the plugin sees it.
struct ProxyModel {
    options: usize,
    observation_space: Space,
    action_space: Space,
    host: *const HostModel,
}

impl ProxyModel {
    fn new(request: &Value, host: *const HostModel) -> std::result::Result<Self, String> {
        if host.is_null() {
            return Err("the host passed no model callbacks".into());
        }
        let space = |key: &str| -> std::result::Result<Space, String> {
            serde_json::from_value(request[key].clone())
                .map_err(|e| format!("weights request: {key}: {e}"))
        };
        Ok(ProxyModel {
            options: request["options"].as_u64().unwrap_or(0) as usize,
            observation_space: space("observation_space")?,
            action_space: space("action_space")?,
            host,
        })
    }

    fn call(
        &self,
        f: impl FnOnce(&HostModel, *mut Output) -> u32,
        what: &str,
    ) -> Result<(Vec<f64>, usize, usize)> {
        // SAFETY: the host keeps its callbacks valid for the whole `weights` call.
        let host = unsafe { &*self.host };
        let mut out = Output::empty();
        let status = f(host, &mut out);
        // SAFETY: the host filled `out`; we copy it, then the host's `free` releases it.
        let Reply {
            floats: values,
            rows,
            cols,
            text: msg,
            ..
        } = unsafe { take(&mut out, host.free) };
        if status != abi::STATUS_OK {
            return Err(Error::input(format!("host model ({what})"), msg));
        }
        if values.len() != rows * cols {
            return Err(Error::input(
                format!("host model ({what})"),
                "the host returned a malformed matrix",
            ));
        }
        Ok((values, rows, cols))
    }
}

impl ModelView for ProxyModel {
    fn options(&self) -> usize {
        self.options
    }

    fn observation_space(&self) -> &Space {
        &self.observation_space
    }

    fn action_space(&self) -> &Space {
        &self.action_space
    }

    fn node_features(
        &self,
        node: &str,
        states: &DMatrix<f64>,
        place: &str,
    ) -> Result<DMatrix<f64>> {
        let (v, r, c) = self.call(
            // SAFETY: the host's callback reads the borrowed node name and states only during
            // the call.
            |h, out| unsafe { (h.node_features)(h.ctx, Str::of(node), Mat::of(states), out) },
            place,
        )?;
        Ok(DMatrix::from_vec(r, c, v))
    }

    fn option_posteriors(&self, batch: &Dataset) -> Result<Vec<DMatrix<f64>>> {
        // SAFETY: as above.
        let (v, rows, cols) = self.call(
            |h, out| unsafe { (h.option_posteriors)(h.ctx, out) },
            "option posteriors",
        )?;
        if rows != batch.total_steps() {
            return Err(Error::input(
                "host model (option posteriors)",
                "posteriors are only available for the batch being weighted",
            ));
        }
        let all = DMatrix::from_vec(rows, cols, v);
        let mut start = 0;
        Ok(batch
            .trajectories()
            .iter()
            .map(|t| {
                let m = all.rows(start, t.len()).into_owned();
                start += t.len();
                m
            })
            .collect())
    }
}

unsafe extern "C" fn describe(ctx: *const c_void, out: *mut Output) -> u32 {
    guard(out, || {
        // SAFETY: `ctx` is the leaked `GuestCtx` of this plugin; `out` is valid.
        let g = unsafe { &*(ctx as *const GuestCtx) };
        put_text(unsafe { &mut *out }, g.description.clone());
        Ok(())
    })
}

fn parse_context<T: serde::de::DeserializeOwned>(text: &str) -> std::result::Result<T, String> {
    serde_json::from_str(text).map_err(|e| format!("context: {e}"))
}

unsafe extern "C" fn create(
    ctx: *const c_void,
    family: u32,
    kind: Str,
    params: Str,
    context: Str,
    handle: *mut *mut c_void,
    out: *mut Output,
) -> u32 {
    guard(out, || {
        // SAFETY: `ctx` is this plugin's `GuestCtx`; the strings are valid during the call.
        let g = unsafe { &*(ctx as *const GuestCtx) };
        let (kind, params, context) =
            unsafe { (str_arg(kind)?, str_arg(params)?, str_arg(context)?) };
        let declared = g
            .declaration
            .kinds()
            .iter()
            .find(|k| k.kind == kind && k.factory.family() == family)
            .ok_or_else(|| {
                format!(
                    "this plugin has no {} kind `{kind}`",
                    super::declare::family_name(family)
                )
            })?;
        let params: Value = if params.is_empty() {
            Value::Object(Default::default())
        } else {
            serde_json::from_str(params).map_err(|e| format!("parameters: {e}"))?
        };
        let object = match &declared.factory {
            Factory::FeatureMap(f) => {
                let c: FeatureContext = parse_context(context)?;
                Object::FeatureMap(f(&Params::new(kind, &c.place, &params), &c).map_err(err)?)
            }
            Factory::Activation(f) => {
                let c: ComponentContext = parse_context(context)?;
                Object::Activation(f(&Params::new(kind, &c.place, &params), &c).map_err(err)?)
            }
            Factory::Termination(f) => {
                let c: ComponentContext = parse_context(context)?;
                Object::Termination(f(&Params::new(kind, &c.place, &params), &c).map_err(err)?)
            }
            Factory::SubPolicy(f) => {
                let c: ComponentContext = parse_context(context)?;
                Object::SubPolicy(f(&Params::new(kind, &c.place, &params), &c).map_err(err)?)
            }
            Factory::Environment(f) => {
                let c: EnvironmentContext = parse_context(context)?;
                Object::Environment(f(&Params::new(kind, &c.place, &params), &c).map_err(err)?)
            }
            Factory::Weighter(f) => {
                let c: WeighterContext = parse_context(context)?;
                Object::Weighter(f(&Params::new(kind, &c.place, &params), &c).map_err(err)?)
            }
        };
        // SAFETY: `handle` is a valid out-pointer provided by the host.
        unsafe { *handle = Box::into_raw(Box::new(object)) as *mut c_void };
        Ok(())
    })
}

unsafe extern "C" fn destroy(handle: *mut c_void) {
    if handle.is_null() {
        return;
    }
    let _ = caught(|| {
        // SAFETY: `handle` came from `create` and is destroyed once.
        drop(unsafe { Box::from_raw(handle as *mut Object) });
    });
}

unsafe extern "C" fn call(handle: *mut c_void, m: u32, args: *const Args, out: *mut Output) -> u32 {
    guard(out, || {
        if handle.is_null() || args.is_null() || out.is_null() {
            return Err("null handle or argument".into());
        }
        // SAFETY: the host passes a live handle from `create`, valid arguments and output; it
        // holds the object exclusively for mutating methods and shares it only for reading ones.
        unsafe {
            let args = &*args;
            let out = &mut *out;
            if is_mutating(m) {
                dispatch_mut(&mut *(handle as *mut Object), m, args, out)
            } else {
                dispatch_ref(&*(handle as *const Object), m, args, out)
            }
        }
    })
}

unsafe extern "C" fn free(out: *mut Output) {
    // SAFETY: `out` was filled by this plugin.
    let _ = caught(|| unsafe { release(out) });
}

/// Builds the plugin's entry table from its declaration (called once by the code that
/// [`export_plugin!`](crate::export_plugin) generates). Returns null if the declaration panics
/// or names its kinds badly; the host then refuses the plugin with a message.
pub fn entry(declare: fn() -> PluginDeclaration) -> *const PluginApi {
    let built = caught(|| {
        let declaration = declare();
        let description = declaration.describe().to_string();
        GuestCtx {
            declaration,
            description,
        }
    });
    match built {
        Ok(ctx) => {
            let ctx: &'static GuestCtx = Box::leak(Box::new(ctx));
            let api: &'static PluginApi = Box::leak(Box::new(PluginApi {
                abi_version: abi::ABI_VERSION,
                size: std::mem::size_of::<PluginApi>(),
                ctx: ctx as *const GuestCtx as *const c_void,
                describe,
                create,
                destroy,
                call,
                free,
            }));
            api
        }
        Err(payload) => {
            let message = caught_message(&*payload).replace('\0', " ");
            let _ = DECLARATION_ERROR.set(CString::new(message).unwrap_or_default());
            std::ptr::null()
        }
    }
}

/// Why [`entry`] returned null: the declaration's panic message.
static DECLARATION_ERROR: OnceLock<CString> = OnceLock::new();

/// The message of the panic that made [`entry`] return null, or null (what the symbol
/// [`abi::DECLARATION_ERROR_SYMBOL`] that [`export_plugin!`](crate::export_plugin) generates
/// returns).
pub fn declaration_error() -> *const c_char {
    DECLARATION_ERROR
        .get()
        .map_or(std::ptr::null(), |m| m.as_ptr())
}
