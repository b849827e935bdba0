//! The allocator settings of the `optinf` program (not of the library, which leaves its host
//! process's allocator alone).
//!
//! glibc's malloc starts a process with a trim threshold of 128 KiB: whenever the free memory at
//! the top of a heap exceeds it, it is handed back to the system, and the next allocation of that
//! size faults in fresh zeroed pages again. Its heuristics raise the thresholds only when a block
//! it served by `mmap` is freed, and only to that block's size (the trim threshold to twice that),
//! so the free space at the top of a heap, made of many such blocks, still goes back to the
//! system. An RL run allocates and frees
//! the same per-iteration buffers (the E-step's tables and posteriors, the rollouts, the M-step's
//! weights) hundreds of times: on `experiments/grid-worlds.json` the page faults, page clearing and
//! `madvise` calls were about a tenth of the run (`docs/performance.md`, tenth session).
//!
//! So the program starts glibc where its heuristics end for a long-running process: blocks of up
//! to 32 MiB come from the heap (glibc's own ceiling for its dynamic mmap threshold on 64-bit
//! systems) and up to 64 MiB of free memory stays with the process (twice that, glibc's own ratio).
//! No value computed depends on it. A user who sets the thresholds (the `GLIBC_TUNABLES`
//! variable's `glibc.malloc.*` entries, or `MALLOC_TRIM_THRESHOLD_` / `MALLOC_MMAP_THRESHOLD_`)
//! keeps them.

/// Blocks up to this size are served from the heap, not by `mmap`.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const MMAP_THRESHOLD: i32 = 32 << 20;
/// Free memory at the top of a heap up to this size is kept for the next allocations.
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const TRIM_THRESHOLD: i32 = 64 << 20;

/// Whether the user has set glibc's malloc thresholds in the environment.
fn user_set_thresholds() -> bool {
    let legacy = std::env::var_os("MALLOC_TRIM_THRESHOLD_").is_some()
        || std::env::var_os("MALLOC_MMAP_THRESHOLD_").is_some();
    user_set(&std::env::var("GLIBC_TUNABLES").unwrap_or_default(), legacy)
}

/// Whether `tunables` (the `GLIBC_TUNABLES` value, `name=value` entries separated by `:`) sets a
/// `glibc.malloc.*` tunable, or `legacy` (a `MALLOC_*_THRESHOLD_` variable is set).
fn user_set(tunables: &str, legacy: bool) -> bool {
    legacy || tunables.split(':').any(|t| t.starts_with("glibc.malloc."))
}

/// Sets the thresholds of the module docs, unless the user set them (glibc on Linux only;
/// elsewhere nothing).
#[allow(unsafe_code)]
pub fn keep_freed_memory() {
    if user_set_thresholds() {
        return;
    }
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: `mallopt` only changes the allocator's parameters; it is called at the start of
    // `main`, before any other thread exists. A refusal (return value 0) leaves the defaults.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD);
        libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD);
    }
}

#[cfg(test)]
mod tests {
    use super::user_set;

    /// The user's own malloc settings are kept, whatever else `GLIBC_TUNABLES` holds.
    #[test]
    fn user_settings_win() {
        assert!(!user_set("", false));
        assert!(!user_set("glibc.cpu.hwcaps=-AVX2", false));
        assert!(user_set("glibc.malloc.trim_threshold=1", false));
        assert!(user_set(
            "glibc.cpu.hwcaps=-AVX2:glibc.malloc.mmap_threshold=5",
            false
        ));
        assert!(user_set("", true));
    }
}
