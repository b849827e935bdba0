//! `optinf bench`: the benchmark suite.

use std::path::PathBuf;

use crate::bench::{BenchOptions, Figure, derived, run as run_suite};
use optinf_framework::Error;

pub fn run(
    json: bool,
    quick: bool,
    only: Vec<String>,
    plugin: Option<PathBuf>,
) -> Result<(), Error> {
    let opts = BenchOptions {
        quick,
        only,
        plugin,
    };
    let mut print = |f: &Figure| {
        println!("{}", f.line());
        if json {
            println!("JSON {}", f.json());
        }
    };
    let figures = run_suite(&opts, &mut print)?;
    for d in derived(&figures) {
        println!("{}: {}", d["name"].as_str().unwrap_or_default(), d["value"]);
        if json {
            println!("JSON {d}");
        }
    }
    Ok(())
}
