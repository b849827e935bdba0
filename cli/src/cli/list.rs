//! `optinf list`: every registered kind with its origin.

use optinf_framework::Error;

pub fn run(plugins: &[std::path::PathBuf]) -> Result<(), Error> {
    let registry = optinf::registry_with_plugins(plugins)?;
    let mut family = "";
    for k in registry.kinds() {
        if k.family != family {
            family = k.family;
            println!("{family}:");
        }
        println!(
            "  {:<20} {:<32} {}",
            k.kind,
            k.origin.to_string(),
            k.summary
        );
    }
    Ok(())
}
