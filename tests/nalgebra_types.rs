//! A robot program's own nalgebra 0.35 types go straight into usat: the
//! `nalgebra` this test names is the package's dependency, resolved as a
//! user's `nalgebra = "0.35"` would be, and `usat::nalgebra` is the same
//! crate (were they different versions, this file would not compile).

use nalgebra::{Point3, Vector3};
use usat::{
    Body, Estimator, LeastSquares, MeasurementEvent, PositionSolver, TightEkf, TightEkfConfig,
    Transmitter,
};

#[test]
fn the_users_points_reach_the_solver_and_the_filter() {
    let layout: Vec<Transmitter> = [
        (0.0, 0.0, 2.8),
        (5.0, 0.0, 2.5),
        (5.0, 5.0, 2.8),
        (0.0, 5.0, 2.5),
    ]
    .into_iter()
    .zip(1..)
    .map(|((x, y, z), id)| Transmitter::new(id, x, y, z))
    .collect();
    let receiver: Point3<f64> = Point3::new(1.2, 0.9, 0.3);
    let ranges: Vec<f64> = layout
        .iter()
        .map(|t| (t.position - receiver).norm())
        .collect();
    let fix = LeastSquares::default().solve(&layout, &ranges).unwrap();
    let same_type: usat::nalgebra::Point3<f64> = receiver;
    assert!((fix.position - same_type).norm() < 1e-9);

    let offsets = [Vector3::new(0.2, 0.0, 0.0), Vector3::new(-0.2, 0.0, 0.0)];
    let body = Body::from_offsets(&offsets).unwrap();
    let mut filter = TightEkf::new(TightEkfConfig::default(), &layout, body).unwrap();
    let event = MeasurementEvent::new(0.0, 0, offsets.len()).unwrap();
    assert_eq!(filter.update(&event).unwrap(), None);
    assert!(
        filter.no_estimate().is_some(),
        "says why it has no pose yet"
    );
}
