//! A plugin that claims ABI version 999: the host must refuse it before calling anything else.
#![allow(unsafe_code)]

/// The wrong version.
#[unsafe(no_mangle)]
pub extern "C" fn optinf_plugin_abi_version() -> u32 {
    999
}

/// Never called by a correct host; if it were, it would abort the process.
#[unsafe(no_mangle)]
pub extern "C" fn optinf_plugin_api() -> *const u8 {
    std::process::abort()
}
