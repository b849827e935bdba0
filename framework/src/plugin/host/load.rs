//! Loading a plugin library: open it, leak it (a loaded library is never unloaded while the
//! process lives, so its tables and objects outlive every caller), read the ABI version through
//! its own symbol and refuse a mismatch, fetch the entry table and check its version and size
//! again, read the description, check the framework version and the kind names, then register
//! the kinds as `name/kind`.

#![allow(unsafe_code)]

use std::collections::BTreeMap;
use std::ffi::{CStr, c_char};
use std::panic::catch_unwind;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

use serde::Serialize;
use serde_json::Value;

use crate::error::{Error, PluginError, RegistryError, Result};
use crate::plugin::abi::{self, Output, PluginApi, family};
use crate::plugin::buffers::take;
use crate::plugin::declare::family_name;
use crate::registry::{Origin, Registry};

use super::components::{
    ForeignActivation, ForeignFeatureMap, ForeignSubPolicy, ForeignTermination,
};
use super::environment::ForeignEnvironment;
use super::foreign::ForeignSpec;
use super::weighter::ForeignWeighter;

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
    /// The JSON Schema of the kind's spec object, if the plugin publishes one (a plugin built
    /// before schemas existed has none).
    pub schema: Option<Value>,
}

/// A loaded plugin.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadedPlugin {
    /// Its name (namespace).
    pub name: String,
    /// The library file.
    pub path: PathBuf,
    /// The SHA-256 of the library file as it was loaded (hex): loading a plugin runs its code,
    /// so a program says which bytes it ran and a run folder records them.
    pub sha256: String,
    /// The framework version it was built against.
    pub framework_version: String,
    /// Its kinds.
    pub kinds: Vec<PluginKind>,
}

/// The SHA-256 of a file, as lower-case hex.
pub fn file_sha256(path: &Path) -> Result<String> {
    use sha2::{Digest, Sha256};
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect())
}

/// The plugins loaded in this process, by name: the library file, its entry table, its
/// description. Libraries are never unloaded, so the tables stay valid for the life of the
/// process.
type LoadedTable = BTreeMap<String, (PathBuf, &'static PluginApi, LoadedPlugin)>;

fn loaded() -> &'static Mutex<LoadedTable> {
    static LOADED: OnceLock<Mutex<LoadedTable>> = OnceLock::new();
    LOADED.get_or_init(|| Mutex::new(BTreeMap::new()))
}

/// The table, locked for this process's loader.
fn lock_loaded() -> Result<MutexGuard<'static, LoadedTable>> {
    loaded().lock().map_err(|_| {
        Error::input(
            "plugin loader",
            "the plugin table is poisoned by an earlier panic",
        )
    })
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
    let text = unsafe { take(&mut out, api.free) }.text;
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
    let existing = lock_loaded()?
        .values()
        .find(|(p, ..)| *p == canonical)
        .map(|(_, api, info)| (*api, info.clone()));
    let (api, info) = match existing {
        Some(found) => found,
        None => {
            // Hashed before it is opened, so that the bytes named are the bytes that run (a
            // missing file is left to `open`, which says so in its own words).
            let sha256 = if canonical.is_file() {
                file_sha256(&canonical)?
            } else {
                String::new()
            };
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
                    schema: k.get("schema").filter(|s| s.is_object()).cloned(),
                });
            }
            let info = LoadedPlugin {
                name: name.clone(),
                path: canonical.clone(),
                sha256,
                framework_version,
                kinds,
            };
            let mut table = lock_loaded()?;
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

/// Registers the kinds of a loaded plugin in `registry`, each behind a factory that has the
/// plugin create the object and wraps it.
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
                Ok(Box::new(ForeignFeatureMap(spec.create(p, c)?)))
            })?,
            family::ACTIVATION => r.activation(&local, &k.summary, move |p, c| {
                Ok(Box::new(ForeignActivation(spec.create(p, c)?)))
            })?,
            family::TERMINATION => r.termination(&local, &k.summary, move |p, c| {
                Ok(Box::new(ForeignTermination(spec.create(p, c)?)))
            })?,
            family::SUB_POLICY => r.sub_policy(&local, &k.summary, move |p, c| {
                Ok(Box::new(ForeignSubPolicy(spec.create(p, c)?)))
            })?,
            family::ENVIRONMENT => r.environment(&local, &k.summary, move |p, c| {
                Ok(Box::new(ForeignEnvironment(spec.create(p, c)?)))
            })?,
            _ => r.weighter(&local, &k.summary, move |p, c| {
                Ok(Box::new(ForeignWeighter(spec.create(p, c)?)))
            })?,
        }
        if let Some(schema) = &k.schema {
            r.schema(k.family, &local, schema.clone())?;
        }
    }
    Ok(())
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
