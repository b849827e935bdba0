//! A library that is not an optinf plugin: it exports something else.
#![allow(unsafe_code)]

/// Some other export.
#[unsafe(no_mangle)]
pub extern "C" fn hello() -> u32 {
    7
}
