//! Properties every position solver must have, for all inputs.
//!
//! Case counts follow proptest's default (256) and `PROPTEST_CASES`.

use nalgebra::{Point3, Vector3};
use proptest::prelude::*;
use usat::error::Degeneracy;
use usat::geometry::MAX_RECEIVERS;
use usat::{
    Body, Error, Geometric, InverseMatrix, LeastSquares, Pose, PositionSolver, Transmitter,
};

/// A ceiling layout of the kind docs/maths.md §11 checks: four transmitters
/// near the corners of a 3–8 m room, heights 2.3–3.2 m.
fn ceiling_layout() -> impl Strategy<Value = Vec<Transmitter>> {
    (
        3.0..8.0f64,
        3.0..8.0f64,
        prop::array::uniform4((-0.3..0.3f64, -0.3..0.3f64, 2.3..3.2f64)),
    )
        .prop_map(|(w, h, jitter)| {
            let corners = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)];
            corners
                .iter()
                .zip(jitter)
                .enumerate()
                .map(|(i, ((x, y), (dx, dy, z)))| Transmitter::new(i as u32 + 1, x + dx, y + dy, z))
                .collect()
        })
}

/// A receiver inside the room, 0–1.5 m above the floor.
fn receiver_in(layout: &[Transmitter]) -> impl Strategy<Value = Point3<f64>> + use<> {
    let w = layout[1].position.x;
    let h = layout[2].position.y;
    (0.5..w - 0.5, 0.5..h - 0.5, 0.0..1.5f64).prop_map(|(x, y, z)| Point3::new(x, y, z))
}

fn layout_and_receiver() -> impl Strategy<Value = (Vec<Transmitter>, Point3<f64>)> {
    ceiling_layout().prop_flat_map(|layout| {
        let receiver = receiver_in(&layout);
        (Just(layout), receiver)
    })
}

fn exact_ranges(layout: &[Transmitter], p: &Point3<f64>) -> Vec<f64> {
    layout.iter().map(|t| (t.position - p).norm()).collect()
}

/// Whether `p` lies below the plane of every cyclic triple (r, r+1, r+2).
fn below_all_cyclic_planes(layout: &[Transmitter], p: &Point3<f64>) -> bool {
    let n = layout.len();
    (0..n).all(|r| {
        let [a, b, c] = [r, (r + 1) % n, (r + 2) % n].map(|i| layout[i].position);
        let mut normal = (b - a).cross(&(c - a));
        if normal.z < 0.0 {
            normal = -normal;
        }
        (p - a).dot(&normal) < 0.0
    })
}

/// Any f64 at all, weighted towards the awkward ones.
fn any_float() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -20.0..20.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(0.0),
        1 => Just(1e300),
        1 => Just(-1e-300),
        1 => any::<f64>(),
    ]
}

fn any_transmitters() -> impl Strategy<Value = Vec<Transmitter>> {
    prop::collection::vec(
        (any_float(), any_float(), any_float()).prop_map(|(x, y, z)| Transmitter::new(0, x, y, z)),
        0..10,
    )
}

/// Every solver of the crate's list: a new one is tested like the others.
fn solvers() -> Vec<(&'static str, Box<dyn PositionSolver>)> {
    usat::solver::all_solvers()
}

/// Every solver plus the planar least-squares variant, for the no-panic test.
fn all_solvers() -> Vec<Box<dyn PositionSolver>> {
    let mut all: Vec<Box<dyn PositionSolver>> = solvers().into_iter().map(|(_, s)| s).collect();
    all.push(Box::new(LeastSquares {
        known_height: Some(0.0),
        ..LeastSquares::default()
    }));
    all
}

proptest! {
    #[test]
    fn noise_free_ranges_round_trip((layout, truth) in layout_and_receiver()) {
        let d = exact_ranges(&layout, &truth);
        let geometric = Geometric::default().solve(&layout, &d).unwrap();
        prop_assert!((geometric.position - truth).norm() < 1e-8, "geometric {:?}", geometric.position);
        let ls = LeastSquares::default().solve(&layout, &d).unwrap();
        prop_assert!((ls.position - truth).norm() < 1e-8, "least squares {:?}", ls.position);
        prop_assert!(ls.residual_rms < 1e-8);
        // The inverse-matrix method either recovers the point or says the
        // layout is too close to coplanar: never a wrong position.
        match InverseMatrix::default().solve(&layout, &d) {
            Ok(fix) => prop_assert!((fix.position - truth).norm() < 1e-6, "inverse matrix {:?}", fix.position),
            Err(Error::DegenerateLayout { degeneracy: Degeneracy::Coplanar, .. }) => {}
            Err(e) => prop_assert!(false, "inverse matrix: {e}"),
        }
    }

    #[test]
    fn flat_layouts_round_trip_except_inverse_matrix(
        (mut layout, truth) in layout_and_receiver(),
        height in 2.3..3.2f64,
    ) {
        for t in &mut layout {
            t.position.z = height;
        }
        let d = exact_ranges(&layout, &truth);
        for (name, solver) in &solvers()[1..] {
            let fix = solver.solve(&layout, &d).unwrap();
            prop_assert!((fix.position - truth).norm() < 1e-8, "{name}");
        }
        let im = InverseMatrix::default().solve(&layout, &d);
        let is_coplanar = matches!(
            im,
            Err(Error::DegenerateLayout { degeneracy: Degeneracy::Coplanar, .. })
        );
        prop_assert!(is_coplanar, "{:?}", im);
    }

    #[test]
    fn more_transmitters_round_trip(
        (layout, truth) in layout_and_receiver(),
        extra in prop::collection::vec((0.0..1.0f64, 0.0..1.0f64, 2.3..3.2f64), 1..5),
    ) {
        let (w, h) = (layout[1].position.x, layout[2].position.y);
        let mut all = layout.clone();
        all.extend(extra.iter().enumerate().map(|(i, (u, v, z))| {
            Transmitter::new(10 + i as u32, u * w, v * h, *z)
        }));
        let d = exact_ranges(&all, &truth);
        // A receiver above a steep triple plane is resolved by the mirror
        // check only when the two roots differ by more than 6σ_d in range
        // (docs/maths.md §3.3); inside that band the geometric fix may keep the
        // lower root, an error bounded by the band.
        let geometric_tolerance = if below_all_cyclic_planes(&all, &truth) { 1e-6 } else { 0.036 };
        for (name, solver) in &solvers() {
            let tolerance = if *name == "geometric" { geometric_tolerance } else { 1e-6 };
            match solver.solve(&all, &d) {
                Ok(fix) => prop_assert!((fix.position - truth).norm() < tolerance, "{name}: {:?}", fix.position),
                Err(Error::DegenerateLayout { .. }) if *name == "inverse_matrix" => {}
                Err(e) => prop_assert!(false, "{name}: {e}"),
            }
        }
    }

    #[test]
    fn known_height_round_trips((layout, truth) in layout_and_receiver()) {
        let d = exact_ranges(&layout, &truth);
        let planar = LeastSquares { known_height: Some(truth.z), ..LeastSquares::default() };
        let fix = planar.solve(&layout, &d).unwrap();
        prop_assert!((fix.position - truth).norm() < 1e-8, "{:?}", fix.position);
    }

    #[test]
    fn solvers_never_panic_and_ok_is_finite(
        transmitters in any_transmitters(),
        ranges in prop::collection::vec(any_float(), 0..10),
    ) {
        for solver in &all_solvers() {
            if let Ok(fix) = solver.solve(&transmitters, &ranges) {
                prop_assert!(fix.position.coords.iter().all(|v| v.is_finite()), "{:?}", fix);
                prop_assert!(fix.residual_rms.is_finite());
            }
        }
    }

    #[test]
    fn a_bad_range_is_named_by_index(
        (layout, truth) in layout_and_receiver(),
        index in 0usize..4,
        bad in prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), Just(0.0), -10.0..0.0f64],
    ) {
        let mut d = exact_ranges(&layout, &truth);
        d[index] = bad;
        for (name, solver) in &solvers() {
            match solver.solve(&layout, &d) {
                Err(Error::InvalidRange { index: i, value }) => {
                    prop_assert_eq!(i, index, "{}", name);
                    prop_assert!(value.is_nan() && bad.is_nan() || value == bad);
                }
                other => prop_assert!(false, "{name}: {other:?}"),
            }
        }
    }

    #[test]
    fn heading_from_receivers_never_panics(
        points in prop::collection::vec((any_float(), any_float(), any_float()), 0..6),
    ) {
        let body = Body::paper();
        let receivers: Vec<Point3<f64>> = points.iter().map(|&(x, y, z)| Point3::new(x, y, z)).collect();
        if let Ok(pose) = body.pose_from_receivers(&receivers) {
            prop_assert!(pose.heading.is_finite() && pose.position.coords.iter().all(|v| v.is_finite()));
        }
    }

    #[test]
    fn pose_round_trips_through_receivers(
        x in -10.0..10.0f64, y in -10.0..10.0f64, z in -1.0..1.0f64, heading in -10.0..10.0f64,
        offsets in prop::collection::vec((-1.0..1.0f64, -1.0..1.0f64, -0.2..0.2f64), 3..MAX_RECEIVERS),
    ) {
        let offsets: Vec<Vector3<f64>> = offsets.iter().map(|&(a, b, c)| Vector3::new(a, b, c)).collect();
        let body = Body::from_offsets(&offsets).unwrap();
        let pose = Pose::new(x, y, z, heading);
        let mut buf = [Point3::origin(); MAX_RECEIVERS];
        let receivers = body.receiver_positions(&pose, &mut buf);
        for estimate in [body.pose_from_receivers(receivers), body.fit_pose(receivers)] {
            match estimate {
                Ok(est) => {
                    prop_assert!((est.position - pose.position).norm() < 1e-9);
                    prop_assert!(usat::geometry::wrap_angle(est.heading - heading).abs() < 1e-9);
                }
                // Offsets drawn almost on top of each other leave no heading.
                Err(Error::HeadingUndetermined { .. }) => {}
                Err(e) => prop_assert!(false, "{e}"),
            }
        }
    }
}
