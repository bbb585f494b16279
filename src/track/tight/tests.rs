//! The tight filter's own tests: its interaction of tracks, `pose_at`'s
//! shortcut, its range rows and its state names.

use super::config::PairBiasSettings;
use super::{TightEkf, TightEkfConfig};
use crate::geometry::Body;
use crate::track::MotionModel;
use crate::track::motion::PSI;
use approx::assert_relative_eq;
use nalgebra::SVector;

fn filter(motion: MotionModel) -> TightEkf {
    let config = TightEkfConfig {
        motion,
        ..TightEkfConfig::default()
    };
    TightEkf::new(
        config,
        &crate::geometry::paper_layout_sloped(),
        Body::paper(),
    )
    .unwrap()
}

/// The interaction of two tracks (docs/maths.md §10.5e): the smooth
/// one moves toward the agile one by its share, its covariance takes in
/// the agile one's and the spread between them, and it stays sound;
/// tracks of two sizes are left as they are.
#[cfg(feature = "sim")]
#[test]
fn the_smooth_track_is_drawn_toward_the_agile_one_by_its_share() {
    use super::track::Track;
    use crate::estimator::Estimator;
    use crate::track::motion::FIRST_OWN;
    let mut f = filter(MotionModel::ConstantTurnRate);
    let scenario = crate::sim::Scenario::paper(1.0);
    for firing in scenario.simulate(3).unwrap().take(40) {
        f.update(&firing.event).unwrap();
    }
    let agile = f.run.track.clone();
    let mut smooth = agile.clone();
    let k = FIRST_OWN;
    let (v, pv) = agile.active().unwrap().entry(k);
    smooth.active_mut().unwrap().set_entry(k, v + 0.1, 4.0 * pv);
    smooth.active_mut().unwrap().set_smooth();
    let mut s = smooth.clone();
    assert!(agile.mix_into(&mut s, &f.system, 0.3));
    let s = s.active().unwrap();
    let d: f64 = -0.1;
    assert_relative_eq!(s.entry(k).0, v + 0.1 + 0.3 * d, epsilon = 1e-12);
    assert_relative_eq!(
        s.entry(k).1,
        0.7 * 4.0 * pv + 0.3 * pv + 0.3 * 0.7 * d * d,
        epsilon = 1e-12
    );
    // The rest of the state, alike in both, is unchanged.
    let x = crate::track::motion::X;
    assert_relative_eq!(
        s.entry(x).0,
        agile.active().unwrap().entry(x).0,
        epsilon = 1e-12
    );
    assert!(s.covariance_is_sound());
    let mut lost = Track::Lost;
    assert!(!agile.mix_into(&mut lost, &f.system, 0.3));
    assert!(lost.active().is_none());
}

/// [`System::arrival_row`] with the filter's motion model.
struct Row<'a, const N: usize> {
    filter: &'a TightEkf,
    x: SVector<f64, N>,
    pair: (usize, usize),
}

impl<const N: usize> crate::track::motion::MotionVisitor for Row<'_, N> {
    type Output = (SVector<f64, N>, f64);
    fn visit<M: crate::track::motion::Motion>(self, motion: M) -> Self::Output {
        let (i, j) = self.pair;
        // At a reception 3 ms after the state's time, through the motion.
        let x = &self.x;
        self.filter
            .system
            .arrival_row(motion, x, x[PSI].sin_cos(), 0.003, i, j)
    }
}

/// `pose_at`'s shortcut (only the pose rows of the prediction) gives
/// what the whole prediction gives, for every model, with sensor states
/// and with pair biases.
#[cfg(feature = "sim")]
#[test]
fn pose_at_is_the_pose_part_of_the_full_prediction() {
    use crate::estimator::Estimator;
    use crate::sim::Scenario;
    use crate::track::smooth::Smoothable;
    use crate::track::{GyroSettings, OdometrySettings, PairBiasSettings};
    let scenario = Scenario::paper(0.8);
    for &motion in MotionModel::ALL {
        for extra in 0..3 {
            let mut config = TightEkfConfig {
                motion,
                ..TightEkfConfig::default()
            };
            match extra {
                1 => {
                    config.odometry = Some(OdometrySettings::default());
                    if motion.slot("yaw_rate").is_some() {
                        config.gyro = Some(GyroSettings::default());
                    }
                }
                2 => {
                    config.pair_bias = Some(PairBiasSettings {
                        sigma: 0.01,
                        correlation_time: 1.0,
                    });
                }
                _ => {}
            }
            let mut f =
                TightEkf::new(config, &scenario.transmitters, scenario.body.clone()).unwrap();
            for firing in scenario.simulate(2).unwrap().take(40) {
                f.update(&firing.event).unwrap();
            }
            let now = f.estimate().unwrap().time;
            // The mix runs but with wheels or a gyro: the mixture's
            // prediction is checked too.
            let mixing = f.run.reported_mix().is_some_and(|m| m.is_running());
            assert_eq!(mixing, extra != 1, "{motion:?} {extra}");
            for ahead in [0.0, 0.01, 0.05, 0.3] {
                let quick = f.pose_at(now + ahead).unwrap();
                let full = f.predicted_state(now + ahead).unwrap();
                let p = quick.pose.position;
                for (k, v) in [p.x, p.y, p.z].into_iter().enumerate() {
                    assert_relative_eq!(v, full.mean[k], epsilon = 1e-12);
                }
                let dpsi = crate::geometry::wrap_angle(quick.pose.heading - full.mean[PSI]);
                assert!(dpsi.abs() < 1e-12, "{motion:?} {extra} {ahead}");
                let c = quick.covariance.unwrap();
                for i in 0..4 {
                    for j in 0..4 {
                        assert_relative_eq!(
                            c[(i, j)],
                            full.covariance[(i, j)],
                            epsilon = 1e-15,
                            max_relative = 1e-9
                        );
                    }
                }
            }
        }
    }
}

fn check_range_rows<const N: usize>(f: &TightEkf, x: SVector<f64, N>) {
    let range = |x: &SVector<f64, N>, i, j| {
        f.system.config.motion.visit(Row {
            filter: f,
            x: *x,
            pair: (i, j),
        })
    };
    for (i, j) in [(0, 0), (1, 1), (2, 2), (3, 3), (2, 0)] {
        let (row, _) = range(&x, i, j);
        for k in 0..N {
            let step = 1e-6;
            let (mut up, mut down) = (x, x);
            up[k] += step;
            down[k] -= step;
            let numeric = (range(&up, i, j).1 - range(&down, i, j).1) / (2.0 * step);
            assert_relative_eq!(row[k], numeric, epsilon = 1e-8);
        }
    }
}

#[test]
fn range_rows_match_finite_differences() {
    let x = [1.3, 2.2, 0.1, -2.4, 1.003, 0.7, 0.2, 0.3];
    for &motion in MotionModel::ALL {
        match motion.state_len() {
            6 => check_range_rows(&filter(motion), SVector::<f64, 6>::from_fn(|i, _| x[i])),
            7 => check_range_rows(&filter(motion), SVector::<f64, 7>::from_fn(|i, _| x[i])),
            _ => check_range_rows(&filter(motion), SVector::<f64, 8>::from_fn(|i, _| x[i])),
        }
    }
}

#[test]
fn state_names_follow_the_model_and_the_biases() {
    let f = filter(MotionModel::Sideslip);
    let names: Vec<String> = f.state_names().collect();
    assert_eq!(
        names,
        [
            "x", "y", "z", "heading", "alpha", "speed", "yaw_rate", "sideslip"
        ]
    );
    let config = TightEkfConfig {
        pair_bias: Some(PairBiasSettings {
            sigma: 0.01,
            correlation_time: 5.0,
        }),
        ..TightEkfConfig::default()
    };
    let f = TightEkf::new(
        config,
        &crate::geometry::paper_layout_sloped(),
        Body::paper(),
    )
    .unwrap();
    let names: Vec<String> = f.state_names().collect();
    assert_eq!(names.len(), 7 + 16);
    assert_eq!(names[7], "bias_0_0");
    assert_eq!(names[22], "bias_3_3");
}

#[test]
fn known_temperature_tightens_the_alpha_prior() {
    let c = TightEkfConfig::default()
        .with_known_temperature(25.0, 0.5)
        .unwrap();
    assert_relative_eq!(
        c.speed_of_sound,
        crate::ranging::speed_of_sound(25.0).unwrap()
    );
    assert!(c.alpha_prior_sigma < 0.001);
    assert!(
        TightEkfConfig::default()
            .with_known_temperature(25.0, f64::NAN)
            .is_err()
    );
}
