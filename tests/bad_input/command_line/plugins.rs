//! Command-line cases: `--plugin` and `optinf plugin check`.

use crate::harness::CliCase;

pub fn cases() -> Vec<CliCase> {
    vec![
        // --- plugins ---
        CliCase {
            name: "--plugin: missing file",
            files: &[],
            args: &["--plugin", "no-such-plugin.so", "list"],
            contains: &[
                "no-such-plugin.so",
                "cannot load the plugin library",
                "cdylib",
            ],
        },
        CliCase {
            name: "--plugin: not a library",
            files: &[("fake.so", "this is text")],
            args: &["--plugin", "fake.so", "list"],
            contains: &["fake.so", "cannot load the plugin library"],
        },
        CliCase {
            name: "--plugin: another ABI version",
            files: &[],
            args: &["--plugin", "{lib:optinf_test_plugin_broken_abi}", "list"],
            contains: &[
                "optinf_test_plugin_broken_abi",
                "ABI version 999",
                "rebuild the plugin",
            ],
        },
        CliCase {
            name: "--plugin: no entry point",
            files: &[],
            args: &["--plugin", "{lib:optinf_test_plugin_no_entry}", "list"],
            contains: &[
                "optinf_test_plugin_no_entry",
                "not an optinf plugin",
                "export_plugin!",
            ],
        },
        CliCase {
            name: "--plugin: panics while declaring",
            files: &[],
            args: &[
                "--plugin",
                "{lib:optinf_test_plugin_panicking_declaration}",
                "list",
            ],
            contains: &[
                "optinf_test_plugin_panicking_declaration",
                "panicked while declaring",
            ],
        },
        CliCase {
            name: "plugin check: missing file",
            files: &[],
            args: &["plugin", "check", "no-such-plugin.so"],
            contains: &["no-such-plugin.so", "cannot load the plugin library"],
        },
    ]
}
