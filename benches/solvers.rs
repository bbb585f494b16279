//! One position fix per solver, with the paper's four transmitters and with
//! eight. Inputs are seeded noisy ranges prepared outside the timed loop.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use std::hint::black_box;
use usat::geometry::paper_layout_sloped;
use usat::solver::{SolverVisitor, each_solver};
use usat::{PositionSolver, Transmitter};

fn eight_transmitters() -> Vec<Transmitter> {
    let mut layout = paper_layout_sloped().to_vec();
    layout.extend([
        Transmitter::new(5, 2.5, 0.0, 2.9),
        Transmitter::new(6, 5.0, 2.5, 2.6),
        Transmitter::new(7, 2.5, 5.0, 2.7),
        Transmitter::new(8, 0.0, 2.5, 3.0),
    ]);
    layout
}

/// Noisy ranges (σ = 6 mm) from a random floor point of the 5 m room.
fn noisy_ranges(layout: &[Transmitter], rng: &mut StdRng) -> Vec<f64> {
    let noise = Normal::new(0.0, 0.006).expect("positive sigma");
    let p = Point3::new(rng.random_range(0.5..4.5), rng.random_range(0.5..4.5), 0.0);
    layout
        .iter()
        .map(|t| (t.position - p).norm() + noise.sample(rng))
        .collect()
}

fn bench_solver(c: &mut Criterion, name: &str, solver: &impl PositionSolver) {
    let mut group = c.benchmark_group(name);
    for layout in [paper_layout_sloped().to_vec(), eight_transmitters()] {
        let mut rng = StdRng::seed_from_u64(42);
        group.bench_function(format!("{}_transmitters", layout.len()), |b| {
            b.iter_batched_ref(
                || noisy_ranges(&layout, &mut rng),
                |ranges| solver.solve(black_box(&layout), black_box(ranges)),
                BatchSize::SmallInput,
            )
        });
    }
    group.finish();
}

/// Every solver of the crate's list, each monomorphic.
struct Bench<'a>(&'a mut Criterion);

impl SolverVisitor for Bench<'_> {
    fn visit<S: PositionSolver + std::fmt::Debug + Clone + 'static>(
        &mut self,
        name: &'static str,
        solver: S,
    ) {
        bench_solver(self.0, name, &solver);
    }
}

fn solvers(c: &mut Criterion) {
    each_solver(&mut Bench(c));
}

criterion_group!(benches, solvers);
criterion_main!(benches);
