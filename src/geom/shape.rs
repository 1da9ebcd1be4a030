//! Shape figures of a set of triangles, by their smallest angles: what the checker reports for
//! a cage and what the simplification's reshaping holds no worse (issue 15 compares cages with
//! Nested Cages by them). Points in, figures out; no mesh.

use super::predicates::{smallest_angle, Tri};
use rayon::prelude::*;
use serde::Serialize;

/// How well shaped a cage's triangles are, by their smallest angles: what editing or deforming
/// through the cage feels (issue 15 compares cages with Nested Cages by these figures).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[non_exhaustive]
pub struct TriangleShape {
    /// Share of the triangles, in [0, 1], whose smallest angle is under 10 degrees.
    pub under_10_degrees: f64,
    /// Median of the triangles' smallest angles, in degrees (60 at most).
    pub median_smallest_angle: f64,
    /// The smallest angle of any triangle, in degrees.
    pub smallest_angle: f64,
}

impl TriangleShape {
    /// The figures of the triangles `tris` (all zero when there are none).
    pub fn of(tris: &[Tri]) -> TriangleShape {
        let mut angles: Vec<f64> = tris.par_iter().map(smallest_angle).collect();
        if angles.is_empty() {
            return TriangleShape {
                under_10_degrees: 0.0,
                median_smallest_angle: 0.0,
                smallest_angle: 0.0,
            };
        }
        angles.sort_unstable_by(f64::total_cmp);
        let n = angles.len();
        let under = angles.partition_point(|&a| a < 10.0);
        let median = if n % 2 == 1 {
            angles[n / 2]
        } else {
            0.5 * (angles[n / 2 - 1] + angles[n / 2])
        };
        TriangleShape {
            under_10_degrees: under as f64 / n as f64,
            median_smallest_angle: median,
            smallest_angle: angles[0],
        }
    }
}
