//! The C-compatible boundary between a host and a plugin (`docs/plugins.md`, "What crosses the
//! boundary").
//!
//! Only `#[repr(C)]` structs of pointers, lengths and scalars cross, carrying f64 buffers and
//! UTF-8 JSON; no Rust type whose layout the language does not promise (no `Box<dyn Trait>`, no
//! `String`, no nalgebra type). Whoever allocates a buffer frees it: a plugin's [`Output`] is
//! released with the plugin's [`PluginApi::free`], a host callback's with [`HostModel::free`].
//! Every entry point catches panics and returns [`STATUS_PANIC`] with the message instead.
//!
//! The layout below is version [`ABI_VERSION`]. A host reads a plugin's ABI version through the
//! separate symbol [`ABI_VERSION_SYMBOL`] (a `extern "C" fn() -> u32`, whose signature never
//! changes) before it touches anything else, and refuses a mismatch; it then checks
//! [`PluginApi::abi_version`] and [`PluginApi::size`] again. A plugin built by another compiler
//! version therefore loads (nothing compiler-specific crosses) or is refused with a message.

#![allow(unsafe_code)]

use std::ffi::c_void;

/// The version of this layout. Bump it on any change to a struct or a method number here.
pub const ABI_VERSION: u32 = 1;
/// `extern "C" fn() -> u32`: the plugin's ABI version.
pub const ABI_VERSION_SYMBOL: &str = "optinf_plugin_abi_version";
/// `extern "C" fn() -> *const PluginApi`: the plugin's entry table (null if its declaration
/// failed).
pub const API_SYMBOL: &str = "optinf_plugin_api";
/// `extern "C" fn() -> *const c_char`: why the entry table is null (the message of the panic
/// in the plugin's declaration, a NUL-terminated UTF-8 string that lives as long as the
/// library), or null. Optional: the host reads it only after [`API_SYMBOL`] returned null, and a
/// plugin built before it existed simply lacks it.
pub const DECLARATION_ERROR_SYMBOL: &str = "optinf_plugin_declaration_error";

/// The call succeeded.
pub const STATUS_OK: u32 = 0;
/// The call failed; `Output::text` holds the message.
pub const STATUS_ERROR: u32 = 1;
/// The callee panicked (caught); `Output::text` holds the message.
pub const STATUS_PANIC: u32 = 2;

/// Trait families, as numbers.
pub mod family {
    /// Feature map.
    pub const FEATURE_MAP: u32 = 1;
    /// Activation policy.
    pub const ACTIVATION: u32 = 2;
    /// Termination policy.
    pub const TERMINATION: u32 = 3;
    /// Sub-policy.
    pub const SUB_POLICY: u32 = 4;
    /// Environment.
    pub const ENVIRONMENT: u32 = 5;
    /// Weighter.
    pub const WEIGHTER: u32 = 6;
}

/// Method numbers of [`PluginApi::call`].
pub mod method {
    /// All: the object's spec (`text`: JSON).
    pub const TO_SPEC: u32 = 1;
    /// Learned components: the parameter vector (`floats`).
    pub const PARAMETERS: u32 = 2;
    /// Learned components: set the parameters from `args.floats`.
    pub const SET_PARAMETERS: u32 = 3;
    /// Learned components: perturb with seed `args.seed` and scale `args.scalar`.
    pub const PERTURB: u32 = 4;
    /// Input width (`scalar`).
    pub const INPUT_DIM: u32 = 5;
    /// Feature map: output space (`text`: JSON).
    pub const OUTPUT_SPACE: u32 = 10;
    /// Feature map: φ of `args.mat` (`floats` rows × cols, column-major).
    pub const TRANSFORM: u32 = 11;
    /// Activation: number of options (`scalar`).
    pub const OPTIONS: u32 = 20;
    /// Activation: log π(o|s) of `args.mat` (`floats` rows × cols).
    pub const LOG_PROBS: u32 = 21;
    /// Activation: fit to φ `mat`, targets `mat2`, weights `floats`, mass `scalar` (`text`: report).
    pub const FIT_ACTIVATION: u32 = 22;
    /// Termination: β of `args.mat` (`floats`).
    pub const PROB_TERMINATE: u32 = 30;
    /// Termination: fit to φ `mat`, targets `floats2`, weights `floats`, mass `scalar`.
    pub const FIT_TERMINATION: u32 = 31;
    /// Sub-policy: log π(a|s) of φ `mat`, actions `mat2` (`flag` 0 discrete, 1 continuous).
    pub const LOG_PROB: u32 = 40;
    /// Sub-policy: an action for the row `floats`, seed `seed` (`floats`, `flag` 0/1).
    pub const SAMPLE: u32 = 41;
    /// Sub-policy: the mean action for the row `floats`.
    pub const MEAN_ACTION: u32 = 42;
    /// Sub-policy: fit to φ `mat`, actions `mat2` (`flag`), weights `floats`, mass `scalar`.
    pub const FIT_SUB_POLICY: u32 = 43;
    /// Environment: observation space (`text`).
    pub const OBSERVATION_SPACE: u32 = 50;
    /// Environment: action space (`text`).
    pub const ACTION_SPACE: u32 = 51;
    /// Environment: the step limit (`scalar`).
    pub const MAX_STEPS: u32 = 52;
    /// Environment: reset with seed `seed` (`floats`: observation).
    pub const RESET: u32 = 53;
    /// Environment: step with the action `floats` (`flag`), seed `seed` (`floats`: observation,
    /// `scalar`: reward, `flag`: bit 0 terminated, bit 1 truncated).
    pub const STEP: u32 = 54;
    /// Weighter: RL weights of the batch in `text` (JSON), the model through `host`, seed
    /// `seed` (`text`: JSON weights).
    pub const WEIGHTS: u32 = 60;
}

/// A borrowed UTF-8 string.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Str {
    /// First byte.
    pub ptr: *const u8,
    /// Length in bytes.
    pub len: usize,
}

/// A borrowed slice of f64.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Floats {
    /// First value.
    pub ptr: *const f64,
    /// Number of values.
    pub len: usize,
}

/// A borrowed column-major matrix of f64.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Mat {
    /// First value (column 0, row 0).
    pub ptr: *const f64,
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
}

/// The inputs of one call. Unused fields are empty.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct Args {
    /// A matrix (features or states).
    pub mat: Mat,
    /// A second matrix (targets or actions).
    pub mat2: Mat,
    /// A vector (weights, a row, parameters, an action).
    pub floats: Floats,
    /// A second vector (termination targets).
    pub floats2: Floats,
    /// A scalar (mass, scale).
    pub scalar: f64,
    /// A seed for the callee's random numbers.
    pub seed: u64,
    /// A flag (action kind: 0 discrete, 1 continuous).
    pub flag: u32,
    /// A JSON text.
    pub text: Str,
    /// The host's model callbacks (weighters), or null.
    pub host: *const HostModel,
}

/// An owned buffer of f64 (a `Vec<f64>` taken apart by the side that allocated it).
#[repr(C)]
#[derive(Debug)]
pub struct OwnedFloats {
    /// Data (null when empty).
    pub ptr: *mut f64,
    /// Length.
    pub len: usize,
    /// Capacity.
    pub cap: usize,
}

/// An owned UTF-8 buffer.
#[repr(C)]
#[derive(Debug)]
pub struct OwnedBytes {
    /// Data (null when empty).
    pub ptr: *mut u8,
    /// Length.
    pub len: usize,
    /// Capacity.
    pub cap: usize,
}

/// The outputs of one call, allocated by the callee and freed with the callee's `free`.
#[repr(C)]
#[derive(Debug)]
pub struct Output {
    /// Numbers (a matrix column-major when `rows`·`cols` = `len`).
    pub floats: OwnedFloats,
    /// Rows of a matrix output.
    pub rows: usize,
    /// Columns of a matrix output.
    pub cols: usize,
    /// JSON, or the error message.
    pub text: OwnedBytes,
    /// A scalar.
    pub scalar: f64,
    /// A flag.
    pub flag: u32,
}

/// The host's model, as a weighter in a plugin sees it (see [`crate::weighter::ModelView`]).
#[repr(C)]
#[derive(Debug)]
pub struct HostModel {
    /// The host's context.
    pub ctx: *const c_void,
    /// φ of node `node` for `states` (`floats` rows × cols).
    pub node_features:
        unsafe extern "C" fn(ctx: *const c_void, node: Str, states: Mat, out: *mut Output) -> u32,
    /// The option posteriors of the batch being weighted, stacked (`floats` N × K).
    pub option_posteriors: unsafe extern "C" fn(ctx: *const c_void, out: *mut Output) -> u32,
    /// Frees an [`Output`] the host filled.
    pub free: unsafe extern "C" fn(out: *mut Output),
}

/// A plugin's entry table.
#[repr(C)]
#[derive(Debug)]
pub struct PluginApi {
    /// [`ABI_VERSION`] of the plugin.
    pub abi_version: u32,
    /// `size_of::<PluginApi>()` in the plugin.
    pub size: usize,
    /// The plugin's context, passed back to `describe` and `create`.
    pub ctx: *const c_void,
    /// The plugin's description (`text`: JSON with its name, framework version and kinds).
    pub describe: unsafe extern "C" fn(ctx: *const c_void, out: *mut Output) -> u32,
    /// Builds an object of `kind` (unprefixed) of `family` from `params` and `context` (JSON).
    pub create: unsafe extern "C" fn(
        ctx: *const c_void,
        family: u32,
        kind: Str,
        params: Str,
        context: Str,
        handle: *mut *mut c_void,
        out: *mut Output,
    ) -> u32,
    /// Destroys an object.
    pub destroy: unsafe extern "C" fn(handle: *mut c_void),
    /// Calls a method of an object.
    pub call: unsafe extern "C" fn(
        handle: *mut c_void,
        method: u32,
        args: *const Args,
        out: *mut Output,
    ) -> u32,
    /// Frees an [`Output`] the plugin filled.
    pub free: unsafe extern "C" fn(out: *mut Output),
}

// SAFETY: the table is immutable after creation and its context is a `'static` plugin object
// that is itself thread-safe (a `Sync` declaration and registry).
unsafe impl Sync for PluginApi {}
// SAFETY: as above.
unsafe impl Send for PluginApi {}

impl Str {
    /// A borrowed view of `s` (valid while `s` lives).
    pub fn of(s: &str) -> Str {
        Str {
            ptr: s.as_ptr(),
            len: s.len(),
        }
    }

    /// An empty string.
    pub fn empty() -> Str {
        Str {
            ptr: std::ptr::null(),
            len: 0,
        }
    }
}

impl Floats {
    /// A borrowed view of `v`.
    pub fn of(v: &[f64]) -> Floats {
        Floats {
            ptr: v.as_ptr(),
            len: v.len(),
        }
    }

    /// An empty slice.
    pub fn empty() -> Floats {
        Floats {
            ptr: std::ptr::null(),
            len: 0,
        }
    }
}

impl Mat {
    /// A borrowed view of a nalgebra matrix (column-major).
    pub fn of(m: &nalgebra::DMatrix<f64>) -> Mat {
        Mat {
            ptr: m.as_slice().as_ptr(),
            rows: m.nrows(),
            cols: m.ncols(),
        }
    }

    /// An empty matrix.
    pub fn empty() -> Mat {
        Mat {
            ptr: std::ptr::null(),
            rows: 0,
            cols: 0,
        }
    }
}

impl Args {
    /// Arguments with every field empty.
    pub fn empty() -> Args {
        Args {
            mat: Mat::empty(),
            mat2: Mat::empty(),
            floats: Floats::empty(),
            floats2: Floats::empty(),
            scalar: 0.0,
            seed: 0,
            flag: 0,
            text: Str::empty(),
            host: std::ptr::null(),
        }
    }
}

impl Output {
    /// An output with nothing in it.
    pub fn empty() -> Output {
        Output {
            floats: OwnedFloats {
                ptr: std::ptr::null_mut(),
                len: 0,
                cap: 0,
            },
            rows: 0,
            cols: 0,
            text: OwnedBytes {
                ptr: std::ptr::null_mut(),
                len: 0,
                cap: 0,
            },
            scalar: 0.0,
            flag: 0,
        }
    }
}
