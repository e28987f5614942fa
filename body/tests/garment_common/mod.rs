//! Shared by the garment and UV tests.

use drape_body::BodyModel;

/// The default body (the embedded one; `DRAPE_TEST_BODY` points at another `.dbody`).
pub fn body() -> BodyModel {
    match std::env::var("DRAPE_TEST_BODY") {
        Ok(p) => {
            drape_body::file::read(std::path::Path::new(&p))
                .expect("DRAPE_TEST_BODY")
                .0
        }
        Err(_) => drape_body::default_body::default_body().expect("the embedded default body"),
    }
}
