//! The irv volume file format (`.irv`).
//!
//! Planned (issue 3): the byte-level spec in `docs/FORMAT.md`, a deterministic atomic
//! writer and a validating zero-copy reader. The crate holds no code yet; it exists so the
//! workspace layout and the dependency invariants in `ARCHITECTURE.md` hold from the start.
#![cfg_attr(not(feature = "std"), no_std)]
