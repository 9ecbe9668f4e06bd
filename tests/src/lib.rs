//! End-to-end test crate; the tests are in `tests/native/`.
