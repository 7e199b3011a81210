//! The example configuration, built in: `config/sim.toml` (the simulated
//! robot with a patient) and the DBC it names, `config/uhp.dbc`. Programs
//! and the Python package that default to it work outside a checkout by
//! writing it where they need it ([`write`]). `example/` holds symbolic
//! links to the two files, inside the crate, so that a package of the crate
//! (the Python sdist) carries them.

use std::path::{Path, PathBuf};

/// File name and text of each file of the example, the configuration first.
pub const FILES: [(&str, &str); 2] = [
    ("sim.toml", include_str!("../example/sim.toml")),
    ("uhp.dbc", include_str!("../example/uhp.dbc")),
];

/// Write the example into `dir` (created if needed); returns the path of
/// its configuration file.
pub fn write(dir: &Path) -> std::io::Result<PathBuf> {
    std::fs::create_dir_all(dir)?;
    for (name, text) in FILES {
        std::fs::write(dir.join(name), text)?;
    }
    Ok(dir.join(FILES[0].0))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Written anywhere, the example loads with its DBC beside it.
    #[test]
    fn the_written_example_loads_outside_a_checkout() {
        let dir = std::env::temp_dir().join(format!("uhp-example-{}", std::process::id()));
        let path = write(&dir).unwrap();
        let c = crate::config::Config::load(&path).unwrap();
        assert!(c.sim.human.enabled, "the example shows a patient");
        crate::dbc::Dbc::load(&c.dbc_path()).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
