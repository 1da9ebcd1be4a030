//! Fitting from a cage built for the mesh (`cagegen fit` without `--cage`).
//!
//! In: the dense mesh, the options of its cage and of the fit, the cage sizes to try and the
//! max-norm error to stop at. Out: the fit of the lowest max-norm error among those tried, its
//! cage, and every try's error. Each try builds a cage of the mesh's genus ([`crate::cage`]) at
//! the next size and fits it ([`fit`]); the tries stop at the first whose error is at most
//! the goal. More control points do not lower the largest error everywhere (from 700 to 1000
//! cage vertices the armadillo's one-level error went from 1.28e-2 to 9.71e-3, the elk's from
//! 6.87e-3 to 1.04e-2; BENCHMARKS.md, session 17), so a larger cage is tried only when the
//! smaller one misses the goal, and the best is kept either way.

use super::{fit, ControlMesh, FitOptions, FitResult, SubdivError};
use crate::pipeline::{cage, Cage, CageOptions, Error, Target};
use crate::TriMesh;

/// The cage sizes [`fit_own_cage`] tries, and when it stops.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub struct OwnCageOptions {
    /// Cage vertex counts to try, in order (each at least 4). Default value:
    /// `[700, 1000]` (the paper's 693-vertex setting, then the armadillo's).
    pub vertices: Vec<usize>,
    /// A try whose max-norm error (mesh normalized to `[-1, 1]^3`) is at most this ends the
    /// tries; zero or more (0 tries every size). Default value: 1e-2 (issue 18's goal for one
    /// level).
    pub goal: f64,
}

impl Default for OwnCageOptions {
    fn default() -> Self {
        OwnCageOptions {
            vertices: vec![700, 1000],
            goal: 1e-2,
        }
    }
}

impl OwnCageOptions {
    /// These options with the cage sizes to try.
    pub fn with_vertices(mut self, vertices: &[usize]) -> Self {
        self.vertices = vertices.to_vec();
        self
    }

    /// These options with the error that ends the tries.
    pub fn with_goal(mut self, goal: f64) -> Self {
        self.goal = goal;
        self
    }
}

/// One cage size tried by [`fit_own_cage`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
#[non_exhaustive]
pub struct OwnCageTry {
    /// Vertices of the cage.
    pub vertices: usize,
    /// Its fit's max-norm error, normalized.
    pub max_error: f64,
    /// Its fit's RMS error, normalized.
    pub rms_error: f64,
    /// Seconds building the cage.
    pub cage_seconds: f64,
    /// Seconds fitting.
    pub fit_seconds: f64,
}

/// What [`fit_own_cage`] returns.
#[derive(Clone, Debug)]
#[non_exhaustive]
pub struct OwnCageFit {
    /// The fit of the lowest max-norm error.
    pub fit: FitResult,
    /// The cage it started from.
    pub cage: Cage,
    /// Every try fitted, in order.
    pub tries: Vec<OwnCageTry>,
    /// Why the tries stopped before the goal or the last size, when a cage or a fit failed
    /// after an earlier size was fitted.
    pub stopped: Option<OwnCageError>,
}

/// Why [`fit_own_cage`] failed.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum OwnCageError {
    /// An option of [`OwnCageOptions`] is out of range (`option` is its field's name).
    #[error("{option}: {message}")]
    Option {
        /// The field: `vertices` or `goal`.
        option: &'static str,
        /// What is wrong with it.
        message: String,
    },
    /// A cage could not be built.
    #[error("building a cage of {vertices} vertices: {error}")]
    Cage {
        /// The size asked for.
        vertices: usize,
        /// What went wrong.
        error: Error,
    },
    /// A fit failed.
    #[error("fitting the cage of {vertices} vertices: {error}")]
    Fit {
        /// The cage's size.
        vertices: usize,
        /// What went wrong.
        error: SubdivError,
    },
}

/// Fits a Loop surface to `mesh` from cages built for it (`cage_opts` with each size of `own`
/// in turn as its only target), until one fit's max-norm error is at most `own.goal`; returns
/// the best fit. `progress(vertices, error)` hears of each fit as it ends. The options are
/// checked before any work; when a cage or a fit fails after an earlier size has been fitted,
/// the tries stop there and the best fit so far is returned with the failure in
/// [`OwnCageFit::stopped`].
///
/// ```
/// use cagegen::subdiv::{fit_own_cage, FitOptions, OwnCageOptions};
/// let mesh = cagegen::TriMesh::new(
///     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
///     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
/// );
/// let own = OwnCageOptions::default().with_vertices(&[20, 30]).with_goal(0.0);
/// let cage_opts = cagegen::CageOptions::default();
/// let r = fit_own_cage(&mesh, &cage_opts, &own, &FitOptions::default(), |_, _| {}).unwrap();
/// assert_eq!(r.tries.len(), 2); // a goal of 0 is never met: both sizes are tried
/// let best = r.tries.iter().map(|t| t.max_error).fold(f64::INFINITY, f64::min);
/// assert_eq!(r.fit.max_error, best);
/// ```
pub fn fit_own_cage(
    mesh: &TriMesh,
    cage_opts: &CageOptions,
    own: &OwnCageOptions,
    fit_opts: &FitOptions,
    mut progress: impl FnMut(usize, f64),
) -> Result<OwnCageFit, OwnCageError> {
    check_own(own)?;
    let mut best: Option<(FitResult, Cage)> = None;
    let mut tries = Vec::new();
    for &vertices in &own.vertices {
        let (r, c) = match fit_one(mesh, cage_opts, vertices, fit_opts) {
            Ok(done) => done,
            Err(e) => match best {
                Some((fit, cage)) => {
                    return Ok(OwnCageFit {
                        fit,
                        cage,
                        tries,
                        stopped: Some(e),
                    })
                }
                None => return Err(e),
            },
        };
        progress(c.mesh.positions.len(), r.max_error);
        tries.push(OwnCageTry {
            vertices: c.mesh.positions.len(),
            max_error: r.max_error,
            rms_error: r.rms_error,
            cage_seconds: c.report.seconds.total,
            fit_seconds: r.seconds.total,
        });
        let met = r.max_error <= own.goal;
        // A NaN error (which no fit should give) never stays the best.
        let better = best
            .as_ref()
            .is_none_or(|(b, _)| b.max_error.is_nan() || r.max_error < b.max_error);
        if better {
            best = Some((r, c));
        }
        if met {
            break;
        }
    }
    match best {
        Some((fit, cage)) => Ok(OwnCageFit {
            fit,
            cage,
            tries,
            stopped: None,
        }),
        None => Err(OwnCageError::Option {
            option: "vertices",
            message: "no cage size to try".into(),
        }),
    }
}

/// The options' ranges: at least one size, each at least 4; a goal of zero or more.
fn check_own(own: &OwnCageOptions) -> Result<(), OwnCageError> {
    let option = |option, message: String| Err(OwnCageError::Option { option, message });
    if own.vertices.is_empty() {
        return option("vertices", "no cage size to try".into());
    }
    if let Some(&n) = own.vertices.iter().find(|&&n| n < 4) {
        return option(
            "vertices",
            format!("a cage has at least 4 vertices, not {n}"),
        );
    }
    if own.goal.is_nan() || own.goal < 0.0 {
        return option(
            "goal",
            format!("must be zero or positive, not {}", own.goal),
        );
    }
    Ok(())
}

/// The cage of `vertices` vertices and its fit.
fn fit_one(
    mesh: &TriMesh,
    cage_opts: &CageOptions,
    vertices: usize,
    fit_opts: &FitOptions,
) -> Result<(FitResult, Cage), OwnCageError> {
    let opts = cage_opts.clone().with_targets([Target::Vertices(vertices)]);
    let c = cage(mesh, &opts).map_err(|error| OwnCageError::Cage { vertices, error })?;
    let control = ControlMesh::Triangles {
        positions: c.mesh.positions.clone(),
        triangles: c.mesh.triangles.clone(),
    };
    let r = fit(mesh, &control, fit_opts).map_err(|error| OwnCageError::Fit { vertices, error })?;
    Ok((r, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetrahedron() -> TriMesh {
        TriMesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
            ],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
    }

    /// A goal the first fit meets ends the tries there; no size, or a goal that is not a
    /// number, is an error, not a panic.
    #[test]
    fn the_tries_stop_at_the_goal() {
        let mesh = tetrahedron();
        let (cage_opts, fit_opts) = (CageOptions::default(), FitOptions::default());
        let own = OwnCageOptions::default()
            .with_vertices(&[20, 30])
            .with_goal(1.0);
        let mut heard = Vec::new();
        let r = fit_own_cage(&mesh, &cage_opts, &own, &fit_opts, |n, e| {
            heard.push((n, e))
        })
        .unwrap();
        assert_eq!(r.tries.len(), 1);
        assert_eq!(r.cage.mesh.positions.len(), 20);
        assert_eq!(heard, [(20, r.fit.max_error)]);
        assert!(r.fit.max_error <= 1.0);
        assert_eq!(r.stopped, None);
        let bad = |own: OwnCageOptions| {
            let e = fit_own_cage(&mesh, &cage_opts, &own, &fit_opts, |_, _| {
                panic!("no work before the options are checked")
            });
            match e {
                Err(OwnCageError::Option { option, .. }) => option,
                e => panic!("{e:?}"),
            }
        };
        let own = OwnCageOptions::default();
        assert_eq!(bad(own.clone().with_vertices(&[])), "vertices");
        assert_eq!(bad(own.clone().with_vertices(&[20, 3])), "vertices");
        assert_eq!(bad(own.clone().with_goal(f64::NAN)), "goal");
        assert_eq!(bad(own.with_goal(-1e-3)), "goal");
    }

    /// A size that cannot be reached after one that was fitted stops the tries and keeps the
    /// fit so far, saying why.
    #[test]
    fn a_later_failure_keeps_the_fit_so_far() {
        let mesh = tetrahedron();
        let own = OwnCageOptions::default()
            .with_vertices(&[20, 5])
            .with_goal(0.0);
        let opts = (CageOptions::default(), FitOptions::default());
        let r = fit_own_cage(&mesh, &opts.0, &own, &opts.1, |_, _| {}).unwrap();
        assert_eq!(r.tries.len(), 1);
        assert_eq!(r.cage.mesh.positions.len(), 20);
        assert!(
            matches!(r.stopped, Some(OwnCageError::Cage { vertices: 5, .. })),
            "{:?}",
            r.stopped
        );
        let first = OwnCageOptions::default().with_vertices(&[5, 20]);
        let e = fit_own_cage(&mesh, &opts.0, &first, &opts.1, |_, _| {});
        assert!(
            matches!(e, Err(OwnCageError::Cage { vertices: 5, .. })),
            "{e:?}"
        );
    }
}
