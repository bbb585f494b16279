//! Measurements as units: a kind defined outside the crate is fused
//! through the public trait, a bad row is refused with the filter
//! unchanged, and the barometer (one file in the filter) improves the
//! height on a floor.

use usat::sim::cases::{self, ErrorTrace};
use usat::sim::{Scenario, SimulatedBarometer};
use usat::track::StateKind;
use usat::track::measure::{Jacobian, Measurement, MeasurementRow, StateView, Taken};
use usat::{BarometerSettings, Error, Estimator, TightEkf, TightEkfConfig};

/// The body's x read off an overhead camera, metres: a measurement the
/// crate does not know.
struct CameraX {
    x: f64,
    sigma: f64,
}

impl Measurement for CameraX {
    fn row(&self, state: &StateView<'_>, _k: usize, _taken: Taken) -> Option<MeasurementRow> {
        let x = state.slot(StateKind::X)?;
        Some(MeasurementRow {
            jacobian: Jacobian::Unit(x),
            innovation: self.x - state.at(x),
            variance: self.sigma * self.sigma,
        })
    }
}

/// A row that reads a slot the state does not have.
struct OutOfState;

impl Measurement for OutOfState {
    fn row(&self, state: &StateView<'_>, _k: usize, _taken: Taken) -> Option<MeasurementRow> {
        Some(MeasurementRow {
            jacobian: Jacobian::Unit(state.len() + 3),
            innovation: 0.1,
            variance: 1.0,
        })
    }
}

fn started_filter(scenario: &Scenario) -> TightEkf {
    let mut filter = TightEkf::new(
        TightEkfConfig::default(),
        &scenario.transmitters,
        scenario.body.clone(),
    )
    .unwrap();
    for firing in scenario.simulate(3).unwrap().take(30) {
        filter.update(&firing.event).unwrap();
    }
    filter
}

#[test]
fn a_measurement_defined_outside_the_crate_is_fused() {
    let scenario = Scenario::paper(0.5);
    let mut filter = started_filter(&scenario);
    let before = filter.estimate().unwrap();
    let sx = before.covariance.unwrap()[(0, 0)].sqrt();
    // A camera one standard deviation east of the estimate, as sure as
    // the track is.
    let reading = CameraX {
        x: before.pose.position.x + sx,
        sigma: sx,
    };
    let after = filter
        .fuse_measurement(before.time, &reading)
        .unwrap()
        .unwrap();
    let moved = after.pose.position.x - before.pose.position.x;
    // Equal variances: the estimate goes halfway, and x's spread shrinks by √2.
    assert!((moved / sx - 0.5).abs() < 0.01, "moved {moved}, σ {sx}");
    let c = after.covariance.unwrap();
    assert!((c[(0, 0)].sqrt() / sx - 0.5f64.sqrt()).abs() < 0.01);
    assert_eq!(filter.readings(), (1, 0, 0));
    // Ten standard deviations off, the gate refuses it (it names no
    // manoeuvre to retry as).
    let wild = CameraX {
        x: after.pose.position.x + 10.0 * sx,
        sigma: sx,
    };
    filter.fuse_measurement(after.time, &wild).unwrap();
    assert_eq!(filter.readings(), (1, 1, 0));
}

#[test]
fn a_row_outside_the_state_is_refused_and_changes_nothing() {
    let scenario = Scenario::paper(0.5);
    let mut filter = started_filter(&scenario);
    let before = filter.state().unwrap();
    let time = filter.estimate().unwrap().time + 0.01;
    assert_eq!(
        filter.fuse_measurement(time, &OutOfState),
        Err(Error::InvalidMeasurementRow { row: 0 })
    );
    assert_eq!(filter.state().unwrap(), before);
}

#[test]
fn a_measurement_cannot_bypass_the_history_of_late_inputs() {
    let scenario = Scenario::paper(0.5);
    let config = TightEkfConfig {
        max_delay: 0.2,
        ..TightEkfConfig::default()
    };
    let mut filter = TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
    let reading = CameraX { x: 1.0, sigma: 0.1 };
    assert!(matches!(
        filter.fuse_measurement(0.0, &reading),
        Err(Error::InvalidSetting { .. })
    ));
}

const SEEDS: std::ops::RangeInclusive<u64> = 1..=6;

fn height_rms(scenario: &Scenario, config: TightEkfConfig) -> f64 {
    let traces = ErrorTrace::runs(scenario, SEEDS, || {
        TightEkf::new(config, &scenario.transmitters, scenario.body.clone())
    })
    .unwrap();
    cases::mean_over(&traces, |t| t.height_rms(2.0, f64::INFINITY)).unwrap()
}

/// On the paper's floor (the height never changes, but the filter is not
/// told so), a barometer whose own height is unknown to a metre still
/// tells the filter that the height does not change.
#[test]
fn a_barometer_steadies_the_height_on_a_floor() {
    let plain = Scenario::paper(1.0);
    let mut with = plain.clone();
    with.sensors.barometer = Some(SimulatedBarometer::default());
    let without = height_rms(&plain, TightEkfConfig::default());
    let config = TightEkfConfig {
        barometer: Some(BarometerSettings::default()),
        ..TightEkfConfig::default()
    };
    let barometer = height_rms(&with, config);
    eprintln!("height RMS: {without:.5} m without, {barometer:.5} m with a barometer");
    // Measured (6 seeds): 3.01 → 2.79 mm.
    assert!(barometer < 0.95 * without);
}

/// A row of any values, some of them not finite.
#[derive(Debug, Clone, Copy)]
struct AnyRow {
    weights: (f64, f64),
    innovation: f64,
    variance: f64,
    pair: bool,
}

impl Measurement for AnyRow {
    fn row(&self, state: &StateView<'_>, _k: usize, _taken: Taken) -> Option<MeasurementRow> {
        let (x, y) = (state.slot(StateKind::X)?, state.slot(StateKind::Y)?);
        Some(MeasurementRow {
            jacobian: if self.pair {
                Jacobian::Pair((x, self.weights.0), (y, self.weights.1))
            } else {
                Jacobian::Unit(x)
            },
            innovation: self.innovation,
            variance: self.variance,
        })
    }
}

fn any_value() -> impl proptest::strategy::Strategy<Value = f64> {
    use proptest::prelude::*;
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(0.0),
        Just(-1.0),
        1e-6..10.0f64,
    ]
}

proptest::proptest! {

    /// A row whose weights, innovation or variance is not finite, or whose
    /// variance is not positive, is refused and leaves the filter as it
    /// was; any other is fused or gated, and the state stays finite.
    #[test]
    fn a_row_of_bad_values_is_refused_and_changes_nothing(
        wa in any_value(), wb in any_value(), innovation in any_value(),
        variance in any_value(), pair in proptest::bool::ANY,
    ) {
        let scenario = Scenario::paper(0.5);
        let mut filter = started_filter(&scenario);
        let before = filter.state().unwrap();
        let time = filter.estimate().unwrap().time + 0.01;
        let row = AnyRow { weights: (wa, wb), innovation, variance, pair };
        let weights_finite = !pair || (wa.is_finite() && wb.is_finite());
        let good = weights_finite && innovation.is_finite() && variance.is_finite() && variance > 0.0;
        let fused = filter.fuse_measurement(time, &row);
        if good {
            proptest::prop_assert!(fused.is_ok(), "{row:?}: {fused:?}");
            let after = filter.state().unwrap();
            proptest::prop_assert!(after.mean.iter().all(|v| v.is_finite()));
        } else {
            proptest::prop_assert_eq!(fused, Err(Error::InvalidMeasurementRow { row: 0 }));
            proptest::prop_assert_eq!(filter.state().unwrap(), before);
        }
    }
}
