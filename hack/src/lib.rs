//! Nothing to call: this crate only turns features on (see its Cargo.toml).
