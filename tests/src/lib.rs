//! Multi-process integration tests live in `tests/`; this crate has no library code.
