//! The geometry kernel, the bottom layer every other module builds on: boxes and a bounding
//! volume hierarchy ([`bvh`]), exact predicates, distances and closest points on triangles
//! ([`predicates`]), planes with filtered exact sides ([`plane`]), triangle shape figures
//! ([`shape`]), and solid angles and generalized winding numbers ([`winding`]). It knows
//! nothing of meshes: its inputs are points, triangles as three corners, and boxes.

pub(crate) mod bvh;
pub(crate) mod plane;
pub(crate) mod predicates;
pub(crate) mod shape;
pub(crate) mod winding;
