//! `optinf list`: every registered kind with its origin.

use optinf_framework::Error;

pub fn run() -> Result<(), Error> {
    let registry = optinf::registry()?;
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
