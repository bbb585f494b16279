//! The crate's solvers in one list, for every conformance test, bench and
//! accuracy table that should take each of them.

use super::{Geometric, InverseMatrix, LeastSquares, PositionSolver};

/// What [`each_solver`] hands the crate's solvers to, one by one: a
/// conformance test, a bench, an accuracy table.
pub trait SolverVisitor {
    /// Does the work with `solver`, named `name` (snake case, as the
    /// `usat accuracy static` table and the benches name it).
    fn visit<S: PositionSolver + std::fmt::Debug + Clone + 'static>(
        &mut self,
        name: &'static str,
        solver: S,
    );
}

/// Declares the crate's solvers in one list: [`each_solver`] and
/// [`SOLVER_NAMES`] come from it, so a new solver is one file plus one
/// line here, and every conformance test, bench and accuracy table that
/// walks the list takes it in.
macro_rules! solvers {
    ($($name:literal => $solver:ident;)*) => {
        /// Hands `visitor` each of the crate's solvers with its defaults,
        /// in the list's order.
        ///
        /// ```
        /// use usat::solver::{each_solver, PositionSolver, SolverVisitor, SOLVER_NAMES};
        /// use usat::geometry::paper_layout_sloped;
        ///
        /// struct Solves(Vec<&'static str>);
        /// impl SolverVisitor for Solves {
        ///     fn visit<S: PositionSolver + std::fmt::Debug + Clone + 'static>(
        ///         &mut self,
        ///         name: &'static str,
        ///         solver: S,
        ///     ) {
        ///         let layout = paper_layout_sloped();
        ///         let ranges: Vec<f64> = layout.iter().map(|t| (t.position.coords.norm())).collect();
        ///         if solver.solve(&layout, &ranges).is_ok() {
        ///             self.0.push(name);
        ///         }
        ///     }
        /// }
        /// let mut solves = Solves(Vec::new());
        /// each_solver(&mut solves);
        /// assert_eq!(solves.0, SOLVER_NAMES);
        /// ```
        pub fn each_solver(visitor: &mut impl SolverVisitor) {
            $(visitor.visit($name, $solver::default());)*
        }

        /// The solvers' names, in the order [`each_solver`] hands them.
        pub const SOLVER_NAMES: &[&str] = &[$($name,)*];
    };
}

/// [`each_solver`]'s solvers boxed, with their names: for a caller that
/// takes them as trait objects (a table, a test over every solver).
#[must_use]
pub fn all_solvers() -> Vec<(&'static str, Box<dyn PositionSolver>)> {
    struct Collect(Vec<(&'static str, Box<dyn PositionSolver>)>);
    impl SolverVisitor for Collect {
        fn visit<S: PositionSolver + std::fmt::Debug + Clone + 'static>(
            &mut self,
            name: &'static str,
            solver: S,
        ) {
            self.0.push((name, Box::new(solver)));
        }
    }
    let mut all = Collect(Vec::with_capacity(SOLVER_NAMES.len()));
    each_solver(&mut all);
    all.0
}

solvers! {
    "inverse_matrix" => InverseMatrix;
    "geometric" => Geometric;
    "least_squares" => LeastSquares;
}
