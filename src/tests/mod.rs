//! Tests of private modules: property tests of the kernel's predicates and winding numbers
//! against exact references, and the convex hull against its definition. They live in the crate
//! because what they test is not public; they name it through `cagegen::`, as the integration
//! tests in `tests/` name the public API.

#[path = "../../tests/common/mod.rs"]
pub(crate) mod common;
mod hull;
mod kernel;
mod predicates_prop;
