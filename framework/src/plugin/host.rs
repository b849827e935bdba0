//! The host side of the boundary: loading a plugin library, checking its versions, registering
//! its kinds under its namespace, and the wrappers that make a foreign object implement the
//! ordinary traits, so that the EM engine cannot tell a plugin from a built-in.
//!
//! Order at load (after abi_stable): open the library, leak it (a loaded library is never
//! unloaded while the process lives), read the ABI version through its own symbol and refuse a
//! mismatch, fetch the entry table and check its version and size again, read the description,
//! check the framework version, then register.

#![allow(unsafe_code)]

use std::collections::BTreeMap;
use std::ffi::{CStr, c_char, c_void};
use std::fmt;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::ptr::NonNull;
use std::sync::{Arc, Mutex, OnceLock};

use nalgebra::{DMatrix, DVector};
use rand::{Rng, RngExt};
use serde::Serialize;
use serde_json::{Value, json};

use crate::component::{
    Activation, FeatureMap, FitNote, FitReport, Parametric, SampleWeights, SubPolicy, Termination,
};
use crate::data::{Action, Actions, Dataset};
use crate::env::{Environment, Step};
pub use crate::error::PluginError;
use crate::error::{Error, RegistryError, Result};
use crate::registry::{Origin, Registry};
use crate::space::Space;
use crate::weighter::{ModelView, RlWeights, Weighter};

use super::abi::{self, Args, Floats, HostModel, Mat, Output, PluginApi, Str, family, method};
use super::buffers::{mat_arg, put_floats, put_text, read_floats, read_text, release, str_arg};
use super::declare::family_name;

/// A kind a loaded plugin offers.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PluginKind {
    /// The family name (`sub_policy`, ...).
    pub family: &'static str,
    /// The family number.
    pub family_id: u32,
    /// The namespaced kind, `name/kind`.
    pub kind: String,
    /// One line saying what it is.
    pub summary: String,
    /// The sample parameters for the conformance kit.
    pub sample_params: Value,
    /// The sample context (JSON of the family's context type).
    pub sample_context: Value,
}

/// A loaded plugin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadedPlugin {
    /// Its name (namespace).
    pub name: String,
    /// The library file.
    pub path: PathBuf,
    /// The framework version it was built against.
    pub framework_version: String,
    /// Its kinds.
    pub kinds: Vec<PluginKind>,
}

/// The plugins loaded in this process, by name: the library file, its entry table, its
/// description. Libraries are never unloaded, so the tables stay valid for the life of the
/// process.
type LoadedTable = BTreeMap<String, (PathBuf, &'static PluginApi, LoadedPlugin)>;

fn loaded() -> &'static Mutex<LoadedTable> {
    static LOADED: OnceLock<Mutex<LoadedTable>> = OnceLock::new();
    LOADED.get_or_init(|| Mutex::new(BTreeMap::new()))
}

fn compatible(plugin: &str, host: &str) -> bool {
    let parts = |v: &str| -> Vec<u64> { v.split('.').filter_map(|p| p.parse().ok()).collect() };
    let (p, h) = (parts(plugin), parts(host));
    match (p.as_slice(), h.as_slice()) {
        ([0, pm, ..], [0, hm, ..]) => pm == hm,
        ([pm, ..], [hm, ..]) => pm == hm,
        _ => false,
    }
}

/// Opens the library at `path` and returns its entry table and description, without registering
/// anything. The same library opened twice returns the table loaded first.
fn open(path: &Path) -> Result<(&'static PluginApi, Value), PluginError> {
    if !path.exists() {
        return Err(PluginError::Open {
            path: path.to_path_buf(),
            message: "no such file".into(),
        });
    }
    // SAFETY: loading a library runs its initialisers; a plugin is code the user chose to run,
    // which is the premise of a plugin system. Nothing of it is called before the version checks.
    let library = unsafe { libloading::Library::new(path) }.map_err(|e| PluginError::Open {
        path: path.to_path_buf(),
        message: match std::error::Error::source(&e) {
            Some(cause) => format!("{e}: {cause}"),
            None => e.to_string(),
        },
    })?;
    // Never unloaded: foreign objects and tables must outlive every caller.
    let library: &'static libloading::Library = Box::leak(Box::new(library));
    // SAFETY: the symbol's signature `extern "C" fn() -> u32` is fixed forever by the ABI.
    let version: libloading::Symbol<'static, unsafe extern "C" fn() -> u32> = unsafe {
        library.get(abi::ABI_VERSION_SYMBOL.as_bytes())
    }
    .map_err(|_| PluginError::MissingEntryPoint {
        path: path.to_path_buf(),
        symbol: abi::ABI_VERSION_SYMBOL.into(),
    })?;
    // SAFETY: as above.
    let plugin_version =
        catch_unwind(|| unsafe { version() }).map_err(|_| PluginError::BadPlugin {
            path: path.to_path_buf(),
            message: "its ABI version function panicked".into(),
        })?;
    if plugin_version != abi::ABI_VERSION {
        return Err(PluginError::AbiMismatch {
            path: path.to_path_buf(),
            plugin: plugin_version,
            host: abi::ABI_VERSION,
        });
    }
    // SAFETY: with the ABI version checked, the entry point has the signature of this version.
    let entry: libloading::Symbol<'static, unsafe extern "C" fn() -> *const PluginApi> = unsafe {
        library.get(abi::API_SYMBOL.as_bytes())
    }
    .map_err(|_| PluginError::MissingEntryPoint {
        path: path.to_path_buf(),
        symbol: abi::API_SYMBOL.into(),
    })?;
    // SAFETY: as above.
    let api = unsafe { entry() };
    if api.is_null() {
        return Err(PluginError::BadPlugin {
            path: path.to_path_buf(),
            message: format!(
                "its declaration failed (it panicked while declaring its kinds: {})",
                declaration_error(library)
            ),
        });
    }
    // SAFETY: a non-null table of this ABI version, living in the never-unloaded library.
    let api: &'static PluginApi = unsafe { &*api };
    if api.abi_version != abi::ABI_VERSION || api.size != std::mem::size_of::<PluginApi>() {
        return Err(PluginError::AbiMismatch {
            path: path.to_path_buf(),
            plugin: api.abi_version,
            host: abi::ABI_VERSION,
        });
    }
    let mut out = Output::empty();
    // SAFETY: the table's functions follow the ABI; `out` is freed by the plugin below.
    let status = unsafe { (api.describe)(api.ctx, &mut out) };
    let text = unsafe { read_text(&out) };
    unsafe { (api.free)(&mut out) };
    if status != abi::STATUS_OK {
        return Err(PluginError::BadPlugin {
            path: path.to_path_buf(),
            message: format!("describing itself failed: {text}"),
        });
    }
    let description: Value = serde_json::from_str(&text).map_err(|e| PluginError::BadPlugin {
        path: path.to_path_buf(),
        message: format!("its description is not JSON: {e}"),
    })?;
    Ok((api, description))
}

/// Loads the plugin at `path` and registers its kinds in `registry` as `name/kind`. Loading a
/// plugin that this process already loaded from the same file registers it again (into a new
/// registry) without reopening it; another file with the same plugin name is refused.
pub fn load_plugin(path: &Path, registry: &mut Registry) -> Result<LoadedPlugin> {
    let path = path.to_path_buf();
    let canonical = std::fs::canonicalize(&path).unwrap_or_else(|_| path.clone());
    let existing = loaded()
        .lock()
        .map_err(|_| {
            Error::input(
                "plugin loader",
                "the plugin table is poisoned by an earlier panic",
            )
        })?
        .values()
        .find(|(p, ..)| *p == canonical)
        .map(|(_, api, info)| (*api, info.clone()));
    let (api, info) = match existing {
        Some(found) => found,
        None => {
            let (api, description) = open(&canonical)?;
            let name = description["name"].as_str().unwrap_or_default().to_string();
            let bad = |message: String| PluginError::BadPlugin {
                path: path.clone(),
                message,
            };
            if name.is_empty()
                || !name
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-')
            {
                return Err(bad(format!(
                    "its name `{name}` is not a valid namespace (lower-case letters, digits, `_`, `-`; it must not be empty, or its kinds would clash with built-in ones)"
                ))
                .into());
            }
            let framework_version = description["framework_version"]
                .as_str()
                .unwrap_or_default()
                .to_string();
            if !compatible(&framework_version, crate::VERSION) {
                return Err(PluginError::FrameworkMismatch {
                    path: path.clone(),
                    name,
                    plugin: framework_version,
                    host: crate::VERSION.into(),
                }
                .into());
            }
            let mut kinds = Vec::new();
            for k in description["kinds"].as_array().cloned().unwrap_or_default() {
                let family_id = k["family"].as_u64().unwrap_or(0) as u32;
                let kind = k["kind"].as_str().unwrap_or_default().to_string();
                if family_name(family_id) == "unknown family" {
                    return Err(bad(format!(
                        "kind `{kind}` has an unknown family number {family_id}"
                    ))
                    .into());
                }
                if kind.contains('/') {
                    return Err(bad(format!(
                        "kind `{kind}` contains `/`; the host adds the namespace"
                    ))
                    .into());
                }
                kinds.push(PluginKind {
                    family: family_name(family_id),
                    family_id,
                    kind: format!("{name}/{kind}"),
                    summary: k["summary"].as_str().unwrap_or_default().to_string(),
                    sample_params: k["sample"]["params"].clone(),
                    sample_context: k["sample"]["context"].clone(),
                });
            }
            let info = LoadedPlugin {
                name: name.clone(),
                path: canonical.clone(),
                framework_version,
                kinds,
            };
            let mut table = loaded().lock().map_err(|_| {
                Error::input(
                    "plugin loader",
                    "the plugin table is poisoned by an earlier panic",
                )
            })?;
            if let Some((p, ..)) = table.get(&name) {
                return Err(PluginError::AlreadyLoaded {
                    name,
                    existing: p.clone(),
                }
                .into());
            }
            table.insert(name, (canonical.clone(), api, info.clone()));
            (api, info)
        }
    };
    register(api, &info, registry)?;
    Ok(info)
}

/// Every plugin loaded in this process.
pub fn loaded_plugins() -> Vec<LoadedPlugin> {
    loaded()
        .lock()
        .map(|t| t.values().map(|(_, _, i)| i.clone()).collect())
        .unwrap_or_default()
}

fn register(
    api: &'static PluginApi,
    info: &LoadedPlugin,
    registry: &mut Registry,
) -> Result<(), RegistryError> {
    let mut r = registry.registrar(Origin::Plugin {
        name: info.name.clone(),
        path: info.path.clone(),
    });
    for k in &info.kinds {
        let local = k.kind[info.name.len() + 1..].to_string();
        let spec = ForeignSpec {
            api,
            plugin: Arc::from(info.name.as_str()),
            family: k.family_id,
            local: local.clone(),
            kind: k.kind.clone(),
        };
        match k.family_id {
            family::FEATURE_MAP => r.feature_map(&local, &k.summary, move |p, c| {
                Ok(
                    Box::new(ForeignFeatureMap(spec.create(p.json(), &to_json(c))?))
                        as Box<dyn FeatureMap>,
                )
            })?,
            family::ACTIVATION => r.activation(&local, &k.summary, move |p, c| {
                Ok(
                    Box::new(ForeignActivation(spec.create(p.json(), &to_json(c))?))
                        as Box<dyn Activation>,
                )
            })?,
            family::TERMINATION => r.termination(&local, &k.summary, move |p, c| {
                Ok(
                    Box::new(ForeignTermination(spec.create(p.json(), &to_json(c))?))
                        as Box<dyn Termination>,
                )
            })?,
            family::SUB_POLICY => r.sub_policy(&local, &k.summary, move |p, c| {
                Ok(
                    Box::new(ForeignSubPolicy(spec.create(p.json(), &to_json(c))?))
                        as Box<dyn SubPolicy>,
                )
            })?,
            family::ENVIRONMENT => r.environment(&local, &k.summary, move |p, c| {
                Ok(
                    Box::new(ForeignEnvironment(spec.create(p.json(), &to_json(c))?))
                        as Box<dyn Environment>,
                )
            })?,
            _ => r.weighter(&local, &k.summary, move |p, c| {
                Ok(
                    Box::new(ForeignWeighter(spec.create(p.json(), &to_json(c))?))
                        as Box<dyn Weighter>,
                )
            })?,
        }
    }
    Ok(())
}

fn to_json<T: Serialize>(v: &T) -> Value {
    serde_json::to_value(v).unwrap_or(Value::Null)
}

/// What a factory needs to create one foreign object.
#[derive(Clone)]
struct ForeignSpec {
    api: &'static PluginApi,
    plugin: Arc<str>,
    family: u32,
    local: String,
    kind: String,
}

impl ForeignSpec {
    fn create(&self, params: &Value, ctx: &Value) -> Result<Foreign> {
        let params = if params.is_null() {
            "{}".to_string()
        } else {
            params.to_string()
        };
        let ctx = ctx.to_string();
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
        let message = unsafe { read_text(&out) };
        unsafe { (self.api.free)(&mut out) };
        let error = |panicked: bool, message: String| -> Error {
            let (plugin, kind, method) = (
                self.plugin.to_string(),
                self.kind.clone(),
                "create".to_string(),
            );
            if panicked {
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
        };
        match status {
            abi::STATUS_OK => {}
            abi::STATUS_PANIC => return Err(error(true, message)),
            _ => return Err(error(false, message)),
        }
        let handle =
            NonNull::new(handle).ok_or_else(|| error(false, "it returned no object".into()))?;
        Ok(Foreign {
            api: self.api,
            handle,
            plugin: self.plugin.clone(),
            kind: self.kind.clone(),
        })
    }
}

/// A foreign object: the plugin's table, the handle, and names for error messages.
struct Foreign {
    api: &'static PluginApi,
    handle: NonNull<c_void>,
    plugin: Arc<str>,
    kind: String,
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

/// The copied outputs of a call.
struct Reply {
    floats: Vec<f64>,
    rows: usize,
    cols: usize,
    text: String,
    scalar: f64,
    flag: u32,
}

impl Foreign {
    /// Calls `method`; `exclusive` must be true exactly for the mutating methods (the caller
    /// holds `&mut self` then).
    fn raw_call(&self, m: u32, args: &Args, what: &str) -> Result<Reply> {
        let mut out = Output::empty();
        // SAFETY: the handle is live, `args` borrows buffers that outlive the call, and `out` is
        // filled by the plugin and freed by it below. Mutating methods reach here only through
        // `call_mut`, which holds `&mut self`.
        let status = unsafe { (self.api.call)(self.handle.as_ptr(), m, args, &mut out) };
        let reply = Reply {
            // SAFETY: the plugin filled the buffers per the ABI.
            floats: unsafe { read_floats(&out) },
            rows: out.rows,
            cols: out.cols,
            text: unsafe { read_text(&out) },
            scalar: out.scalar,
            flag: out.flag,
        };
        // SAFETY: `out` was filled by the plugin.
        unsafe { (self.api.free)(&mut out) };
        let (plugin, kind, method) = (self.plugin.to_string(), self.kind.clone(), what.to_string());
        match status {
            abi::STATUS_OK => Ok(reply),
            abi::STATUS_PANIC => Err(PluginError::Panic {
                plugin,
                kind,
                method,
                message: reply.text,
            }
            .into()),
            _ => Err(PluginError::Call {
                plugin,
                kind,
                method,
                message: reply.text,
            }
            .into()),
        }
    }

    fn call(&self, m: u32, args: &Args, what: &str) -> Result<Reply> {
        self.raw_call(m, args, what)
    }

    fn call_mut(&mut self, m: u32, args: &Args, what: &str) -> Result<Reply> {
        self.raw_call(m, args, what)
    }

    fn bad(&self, what: &str, message: String) -> Error {
        PluginError::BadOutput {
            plugin: self.plugin.to_string(),
            kind: self.kind.clone(),
            method: what.to_string(),
            message,
        }
        .into()
    }

    fn scalar(&self, m: u32, what: &str) -> usize {
        self.call(m, &Args::empty(), what)
            .map_or(0, |r| r.scalar.max(0.0) as usize)
    }

    fn json(&self, m: u32, what: &str) -> Result<Value> {
        let r = self.call(m, &Args::empty(), what)?;
        serde_json::from_str(&r.text)
            .map_err(|e| self.bad(what, format!("text that is not JSON: {e}")))
    }

    fn space(&self, m: u32, what: &str) -> Space {
        self.json(m, what)
            .ok()
            .and_then(|v| serde_json::from_value(v).ok())
            .unwrap_or_else(|| Space::unbounded(1))
    }

    /// A matrix reply of the expected shape with no NaN (and, unless `allow_neg_inf`, no
    /// infinity).
    fn matrix(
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

    fn to_spec(&self) -> Value {
        self.json(method::TO_SPEC, "to_spec").unwrap_or(Value::Null)
    }

    fn parameters(&self) -> Vec<f64> {
        self.call(method::PARAMETERS, &Args::empty(), "parameters")
            .map(|r| r.floats)
            .unwrap_or_default()
    }

    fn set_parameters(&mut self, p: &[f64]) -> Result<()> {
        let args = Args {
            floats: Floats::of(p),
            ..Args::empty()
        };
        self.call_mut(method::SET_PARAMETERS, &args, "set_parameters")
            .map(|_| ())
    }

    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        let args = Args {
            seed: rng.random(),
            scalar: scale,
            ..Args::empty()
        };
        self.call_mut(method::PERTURB, &args, "perturb").map(|_| ())
    }

    fn fit_report(&self, r: Reply, what: &str) -> Result<FitReport> {
        let v: Value = serde_json::from_str(&r.text)
            .map_err(|e| self.bad(what, format!("a fit report that is not JSON: {e}")))?;
        Ok(FitReport {
            iterations: v["iterations"].as_u64().unwrap_or(0) as usize,
            converged: v["converged"].as_bool().unwrap_or(false),
            objective: v["objective"].as_f64(),
            kept_parameters: v["kept_parameters"].as_bool().unwrap_or(false),
            notes: v["notes"]
                .as_array()
                .map(|notes| notes.iter().filter_map(note_from_json).collect())
                .unwrap_or_default(),
        })
    }
}

/// A fit note as it crosses the boundary in a fit report's JSON.
pub(crate) fn note_to_json(note: &FitNote) -> Value {
    match note {
        FitNote::VarianceAtFloor {
            raised,
            dims,
            floor,
        } => json!({
            "kind": "variance_at_floor", "raised": raised, "dims": dims, "floor": floor,
        }),
    }
}

/// The fit note of [`note_to_json`]; `None` for a kind this host does not know (a plugin built
/// against a later framework may send more).
fn note_from_json(v: &Value) -> Option<FitNote> {
    match v["kind"].as_str()? {
        "variance_at_floor" => Some(FitNote::VarianceAtFloor {
            raised: usize::try_from(v["raised"].as_u64()?).ok()?,
            dims: usize::try_from(v["dims"].as_u64()?).ok()?,
            floor: v["floor"].as_f64()?,
        }),
        _ => None,
    }
}

/// Actions as an argument matrix and flag (0 discrete: one column of indices; 1 continuous).
fn actions_matrix(actions: &Actions) -> (DMatrix<f64>, u32) {
    match actions {
        Actions::Discrete(v) => (
            DMatrix::from_iterator(v.len(), 1, v.iter().map(|a| *a as f64)),
            0,
        ),
        Actions::Continuous(m) => (m.clone(), 1),
    }
}

fn action_of(r: &Reply) -> Action {
    if r.flag == 0 {
        Action::Discrete(r.floats.first().copied().unwrap_or(0.0).max(0.0) as usize)
    } else {
        Action::Continuous(r.floats.clone())
    }
}

/// A plugin's feature map.
#[derive(Debug)]
pub struct ForeignFeatureMap(Foreign);
/// A plugin's activation policy.
#[derive(Debug)]
pub struct ForeignActivation(Foreign);
/// A plugin's termination policy.
#[derive(Debug)]
pub struct ForeignTermination(Foreign);
/// A plugin's sub-policy.
#[derive(Debug)]
pub struct ForeignSubPolicy(Foreign);
/// A plugin's environment.
#[derive(Debug)]
pub struct ForeignEnvironment(Foreign);
/// A plugin's weighter.
#[derive(Debug)]
pub struct ForeignWeighter(Foreign);

impl FeatureMap for ForeignFeatureMap {
    fn kind(&self) -> &str {
        &self.0.kind
    }
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn output_space(&self) -> Space {
        self.0.space(method::OUTPUT_SPACE, "output_space")
    }
    fn transform(&self, input: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let args = Args {
            mat: Mat::of(input),
            ..Args::empty()
        };
        let r = self.0.call(method::TRANSFORM, &args, "transform")?;
        self.0.matrix(r, input.nrows(), None, "transform", false)
    }
    fn to_spec(&self) -> Value {
        self.0.to_spec()
    }
}

macro_rules! parametric_impl {
    ($t:ty) => {
        impl Parametric for $t {
            fn kind(&self) -> &str {
                &self.0.kind
            }
            fn to_spec(&self) -> Value {
                self.0.to_spec()
            }
            fn parameters(&self) -> Vec<f64> {
                self.0.parameters()
            }
            fn set_parameters(&mut self, parameters: &[f64]) -> Result<()> {
                self.0.set_parameters(parameters)
            }
        }
    };
}

parametric_impl!(ForeignActivation);
parametric_impl!(ForeignTermination);
parametric_impl!(ForeignSubPolicy);

impl Activation for ForeignActivation {
    fn options(&self) -> usize {
        self.0.scalar(method::OPTIONS, "options")
    }
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn log_probs(&self, phi: &DMatrix<f64>) -> Result<DMatrix<f64>> {
        let args = Args {
            mat: Mat::of(phi),
            ..Args::empty()
        };
        let r = self.0.call(method::LOG_PROBS, &args, "log_probs")?;
        self.0
            .matrix(r, phi.nrows(), Some(self.options()), "log_probs", true)
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &DMatrix<f64>,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let args = Args {
            mat: Mat::of(phi),
            mat2: Mat::of(targets),
            floats: Floats::of(weights.values()),
            scalar: weights.mass(),
            ..Args::empty()
        };
        let r = self.0.call_mut(method::FIT_ACTIVATION, &args, "fit")?;
        self.0.fit_report(r, "fit")
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

impl Termination for ForeignTermination {
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn prob_terminate(&self, phi: &DMatrix<f64>) -> Result<DVector<f64>> {
        let args = Args {
            mat: Mat::of(phi),
            ..Args::empty()
        };
        let r = self
            .0
            .call(method::PROB_TERMINATE, &args, "prob_terminate")?;
        let m = self
            .0
            .matrix(r, phi.nrows(), Some(1), "prob_terminate", false)?;
        if let Some(i) = m.iter().position(|p| !(0.0..=1.0).contains(p)) {
            return Err(self.0.bad(
                "prob_terminate",
                format!("{} at row {i}, not a probability", m[i]),
            ));
        }
        Ok(DVector::from_column_slice(m.as_slice()))
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        targets: &[f64],
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let args = Args {
            mat: Mat::of(phi),
            floats: Floats::of(weights.values()),
            floats2: Floats::of(targets),
            scalar: weights.mass(),
            ..Args::empty()
        };
        let r = self.0.call_mut(method::FIT_TERMINATION, &args, "fit")?;
        self.0.fit_report(r, "fit")
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

impl SubPolicy for ForeignSubPolicy {
    fn input_dim(&self) -> usize {
        self.0.scalar(method::INPUT_DIM, "input_dim")
    }
    fn log_prob(&self, phi: &DMatrix<f64>, actions: &Actions) -> Result<DVector<f64>> {
        let (a, flag) = actions_matrix(actions);
        let args = Args {
            mat: Mat::of(phi),
            mat2: Mat::of(&a),
            flag,
            ..Args::empty()
        };
        let r = self.0.call(method::LOG_PROB, &args, "log_prob")?;
        let m = self.0.matrix(r, phi.nrows(), Some(1), "log_prob", true)?;
        Ok(DVector::from_column_slice(m.as_slice()))
    }
    fn sample(&self, phi_row: &[f64], rng: &mut dyn Rng) -> Result<Action> {
        let args = Args {
            floats: Floats::of(phi_row),
            seed: rng.random(),
            ..Args::empty()
        };
        let r = self.0.call(method::SAMPLE, &args, "sample")?;
        if r.floats.iter().any(|v| !v.is_finite()) {
            return Err(self.0.bad(
                "sample",
                format!("an action with a non-finite value: {:?}", r.floats),
            ));
        }
        Ok(action_of(&r))
    }
    fn mean_action(&self, phi_row: &[f64]) -> Result<Action> {
        let args = Args {
            floats: Floats::of(phi_row),
            ..Args::empty()
        };
        let r = self.0.call(method::MEAN_ACTION, &args, "mean_action")?;
        Ok(action_of(&r))
    }
    fn fit(
        &mut self,
        phi: &DMatrix<f64>,
        actions: &Actions,
        weights: SampleWeights<'_>,
    ) -> Result<FitReport> {
        let (a, flag) = actions_matrix(actions);
        let args = Args {
            mat: Mat::of(phi),
            mat2: Mat::of(&a),
            floats: Floats::of(weights.values()),
            scalar: weights.mass(),
            flag,
            ..Args::empty()
        };
        let r = self.0.call_mut(method::FIT_SUB_POLICY, &args, "fit")?;
        self.0.fit_report(r, "fit")
    }
    fn perturb(&mut self, rng: &mut dyn Rng, scale: f64) -> Result<()> {
        self.0.perturb(rng, scale)
    }
}

impl Environment for ForeignEnvironment {
    fn kind(&self) -> &str {
        &self.0.kind
    }
    fn observation_space(&self) -> Space {
        self.0.space(method::OBSERVATION_SPACE, "observation_space")
    }
    fn action_space(&self) -> Space {
        self.0.space(method::ACTION_SPACE, "action_space")
    }
    fn max_steps(&self) -> usize {
        self.0.scalar(method::MAX_STEPS, "max_steps")
    }
    fn reset(&mut self, rng: &mut dyn Rng) -> Result<Vec<f64>> {
        let args = Args {
            seed: rng.random(),
            ..Args::empty()
        };
        let r = self.0.call_mut(method::RESET, &args, "reset")?;
        if r.floats.iter().any(|v| !v.is_finite()) {
            return Err(self
                .0
                .bad("reset", format!("a non-finite observation {:?}", r.floats)));
        }
        Ok(r.floats)
    }
    fn step(&mut self, action: &Action, rng: &mut dyn Rng) -> Result<Step> {
        let (values, flag) = match action {
            Action::Discrete(a) => (vec![*a as f64], 0),
            Action::Continuous(v) => (v.clone(), 1),
        };
        let args = Args {
            floats: Floats::of(&values),
            flag,
            seed: rng.random(),
            ..Args::empty()
        };
        let r = self.0.call_mut(method::STEP, &args, "step")?;
        if r.floats.iter().any(|v| !v.is_finite()) || !r.scalar.is_finite() {
            return Err(self.0.bad(
                "step",
                format!(
                    "a non-finite observation or reward ({:?}, {})",
                    r.floats, r.scalar
                ),
            ));
        }
        Ok(Step {
            observation: r.floats,
            reward: r.scalar,
            terminated: r.flag & 1 == 1,
            truncated: r.flag & 2 == 2,
        })
    }
    fn to_spec(&self) -> Value {
        self.0.to_spec()
    }
}

/// The host's model and batch behind the callbacks of one `weights` call.
struct HostCtx<'a> {
    model: &'a dyn ModelView,
    batch: &'a Dataset,
}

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

/// RL weights as JSON (log-weights of −∞, a weight of 0, are written `null`).
pub fn weights_to_json(w: &RlWeights) -> Value {
    json!({
        "log_weights": w.log_weights.iter().map(|v| v.iter().map(|x| if x.is_finite() { json!(x) } else { Value::Null }).collect::<Vec<_>>()).collect::<Vec<_>>(),
        "posterior_power": w.posterior_power,
        "diagnostics": w.diagnostics,
    })
}

fn weights_from_json(v: &Value) -> Option<RlWeights> {
    let log_weights = v["log_weights"]
        .as_array()?
        .iter()
        .map(|t| {
            t.as_array().map(|xs| {
                DVector::from_iterator(
                    xs.len(),
                    xs.iter().map(|x| x.as_f64().unwrap_or(f64::NEG_INFINITY)),
                )
            })
        })
        .collect::<Option<Vec<_>>>()?;
    let diagnostics = v["diagnostics"]
        .as_object()
        .map(|o| {
            o.iter()
                .filter_map(|(k, x)| x.as_f64().map(|x| (k.clone(), x)))
                .collect()
        })
        .unwrap_or_default();
    Some(RlWeights {
        log_weights,
        posterior_power: v["posterior_power"].as_f64().unwrap_or(1.0),
        diagnostics,
    })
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

/// The panic message of a plugin whose entry table is null, read through the optional
/// [`abi::DECLARATION_ERROR_SYMBOL`] ("no message" for a plugin without it).
fn declaration_error(library: &libloading::Library) -> String {
    // SAFETY: the symbol, when present, has the signature of abi::DECLARATION_ERROR_SYMBOL.
    let symbol: Result<libloading::Symbol<'_, unsafe extern "C" fn() -> *const c_char>, _> =
        unsafe { library.get(abi::DECLARATION_ERROR_SYMBOL.as_bytes()) };
    let Ok(symbol) = symbol else {
        return "no message: the plugin predates the declaration-error symbol".into();
    };
    // SAFETY: as above; the plugin catches panics in its functions.
    let text = unsafe { symbol() };
    if text.is_null() {
        return "no message".into();
    }
    // SAFETY: a NUL-terminated string that lives as long as the library.
    unsafe { CStr::from_ptr(text) }
        .to_string_lossy()
        .into_owned()
}
