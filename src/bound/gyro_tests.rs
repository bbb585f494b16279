//! The gyro bound's own tests.

use super::*;
use crate::sim::SimulatedGyro;

fn with_gyro(mut scenario: Scenario, end: f64) -> Scenario {
    scenario.sensors.gyro = Some(SimulatedGyro::default());
    scenario.end_time = end;
    scenario
}

/// The sparse prediction is `F P Fᵀ + Q` in full.
#[test]
fn the_prediction_is_the_full_product() {
    let (pairs, n) = (3, PAIRS_FROM + 3);
    let a = DMatrix::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 5) as f64 * 0.1);
    let p0 = &a * a.transpose() + DMatrix::<f64>::identity(n, n);
    let (way, dt) = (Vector3::new(0.03, -0.02, 0.0), 0.05);
    let step = Step {
        way,
        along: way.xy().normalize() * dt,
        dt,
    };
    let (gyro, mut noise) = (SimulatedGyro::default(), Scenario::paper(0.5).noise);
    noise.correlated_sigma = 0.06;
    let speed_noise = 0.3;
    let mut f = DMatrix::<f64>::identity(n, n);
    for k in [HEADING, SIDESLIP] {
        f[(X, k)] = -way.y;
        f[(Y, k)] = way.x;
    }
    (f[(X, SPEED)], f[(Y, SPEED)]) = (step.along.x, step.along.y);
    f[(HEADING, BIAS)] = -dt;
    let keep = (-dt / noise.correlation_time).exp();
    for k in PAIRS_FROM..n {
        f[(k, k)] = keep;
    }
    let mut full = &f * &p0 * f.transpose();
    full[(HEADING, HEADING)] += gyro.noise_density.powi(2) * dt;
    full[(BIAS, BIAS)] += gyro.bias_drift.powi(2) * dt;
    full[(SPEED, SPEED)] += speed_noise * speed_noise * dt;
    for k in PAIRS_FROM..n {
        full[(k, k)] += noise.correlated_sigma.powi(2) * (1.0 - keep * keep);
    }
    let mut p = p0;
    predict(&mut p, &step, speed_noise, &gyro, &noise, pairs);
    assert!((p - full).abs().max() < 1e-12);
}

/// Knowing more only helps: the sideslip told, a wander halved, a
/// quieter gyro each lower the bound.
#[test]
fn what_is_known_lowers_the_bound() {
    let mut scenario = with_gyro(Scenario::paper(0.5), 4.0);
    scenario.noise.correlated_sigma = 0.03;
    scenario.noise.correlation_time = 1.0;
    let end = |s: &Scenario, b: GyroBound| {
        let bound = b.along(s, 1).unwrap().points().last().unwrap().bound;
        (bound.heading.unwrap(), bound.position.p)
    };
    let base = end(&scenario, GyroBound::default());
    let told = GyroBound {
        sideslip_prior_sigma: None,
        ..GyroBound::default()
    };
    let slip_told = end(&scenario, told);
    assert!(slip_told.0 < base.0, "{slip_told:?} {base:?}");
    let mut calmer = scenario.clone();
    calmer.noise.correlated_sigma = 0.015;
    let calm = end(&calmer, GyroBound::default());
    assert!(calm.0 < base.0 && calm.1 < base.1);
    let mut quiet = scenario.clone();
    if let Some(g) = quiet.sensors.gyro.as_mut() {
        g.noise_density /= 10.0;
    }
    assert!(end(&quiet, GyroBound::default()).0 < base.0);
    // Not told the speed, less is known; less still if it may wander.
    let unknown = |acceleration_noise| GyroBound {
        speed: Some(UnknownSpeed {
            prior_sigma: 0.5,
            acceleration_noise,
        }),
        ..GyroBound::default()
    };
    let constant = end(&scenario, unknown(0.0));
    let walking = end(&scenario, unknown(0.3));
    assert!(constant.1 > base.1, "{constant:?} {base:?}");
    assert!(walking.1 > constant.1, "{walking:?}");
    // Pooled over times, and none before the first firing.
    let bound = GyroBound::default().along(&scenario, 1).unwrap();
    let times: Vec<f64> = bound.points().iter().map(|p| p.time).collect();
    let rms = bound.heading_rms(times.iter().copied()).unwrap();
    assert!(rms >= base.0 && rms.is_finite());
    assert!(bound.position_rms(times).unwrap() >= base.1);
    assert_eq!(bound.at(times_before(&bound)), None);
    assert_eq!(bound.heading_rms([times_before(&bound)]), None);
}

fn times_before(bound: &Along) -> f64 {
    bound.points()[0].time - 1.0
}

/// A standing body's ranges fix its position as the standing bound
/// says, when nothing wanders and the heading (a perfect gyro) and α
/// are known.
#[test]
fn standing_with_white_ranges_the_position_is_the_standing_bound() {
    use crate::bound::StandingBound;
    let scenario = with_gyro(Scenario::paper(0.0), 1.0);
    let mut scenario = scenario;
    if let Some(g) = scenario.sensors.gyro.as_mut() {
        (g.noise_density, g.bias_drift) = (1e-9, 0.0);
    }
    let told = GyroBound {
        heading_prior_sigma: 1e-9,
        bias_prior_sigma: 1e-9,
        sideslip_prior_sigma: None,
        speed: None,
    };
    let bound = told.along(&scenario, 2).unwrap();
    let transmitters = scenario.transmitters.len();
    let cycles = bound.points().len() / transmitters;
    let last = bound.points()[cycles * transmitters - 1].bound;
    let pose = scenario.trajectory.state_at(0.0).pose;
    let standing = StandingBound {
        range_sigma: scenario.noise.range_sigma,
        cycles,
        alpha_prior_sigma: None,
        known_height: true,
        offset_prior_sigma: None,
    }
    .at(&scenario.transmitters, &scenario.body, &pose)
    .unwrap();
    // The standing bound finds the heading too; told it, the position
    // is known a little better, never worse (measured: 0.9992 of it).
    let ratio = last.position.p / standing.position.p;
    assert!(ratio > 0.99 && ratio <= 1.0 + 1e-9, "{ratio}");
}

/// Perfect ranges, a perfect gyro, no wander, one receiver: the bound
/// stays finite and never negative, however much is known, the speed
/// told or not.
#[test]
fn extreme_scenarios_give_finite_bounds() {
    use crate::sim::cases;
    let mut cases = Vec::new();
    let mut perfect = with_gyro(Scenario::paper(0.5), 1.0);
    perfect.noise.range_sigma = 0.0;
    cases.push(perfect.clone());
    perfect.noise.correlated_sigma = 0.02;
    if let Some(g) = perfect.sensors.gyro.as_mut() {
        (g.noise_density, g.bias_drift) = (0.0, 0.0);
    }
    cases.push(perfect);
    cases.push(with_gyro(cases::one_receiver(Scenario::paper(0.5)), 1.0));
    let unknown_speed = GyroBound {
        speed: Some(UnknownSpeed {
            prior_sigma: 0.5,
            acceleration_noise: 0.3,
        }),
        ..GyroBound::default()
    };
    for scenario in &cases {
        for settings in [GyroBound::default(), unknown_speed] {
            let bound = settings.along(scenario, 1).unwrap();
            assert!(!bound.points().is_empty());
            for p in bound.points() {
                let (heading, position) = (p.bound.heading.unwrap(), p.bound.position.p);
                assert!(heading.is_finite() && heading >= 0.0, "{p:?}");
                assert!(position.is_finite() && position >= 0.0, "{p:?}");
            }
        }
    }
}

#[test]
fn bad_settings_and_no_gyro_are_errors() {
    let scenario = with_gyro(Scenario::paper(0.5), 0.5);
    let default = GyroBound::default();
    for sigma in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        for bad in [
            GyroBound {
                heading_prior_sigma: sigma,
                ..default
            },
            GyroBound {
                bias_prior_sigma: sigma,
                ..default
            },
            GyroBound {
                sideslip_prior_sigma: Some(sigma),
                ..default
            },
            GyroBound {
                speed: Some(UnknownSpeed {
                    prior_sigma: sigma,
                    acceleration_noise: 0.3,
                }),
                ..default
            },
        ] {
            assert!(bad.along(&scenario, 1).is_err(), "{bad:?}");
        }
    }
    // Beyond a half turn, or a rate no gyro has.
    for bad in [
        GyroBound {
            heading_prior_sigma: 4.0,
            ..default
        },
        GyroBound {
            bias_prior_sigma: 1e3,
            ..default
        },
        GyroBound {
            speed: Some(UnknownSpeed {
                prior_sigma: 0.5,
                acceleration_noise: -0.1,
            }),
            ..default
        },
        GyroBound {
            speed: Some(UnknownSpeed {
                prior_sigma: 0.5,
                acceleration_noise: f64::NAN,
            }),
            ..default
        },
        GyroBound {
            speed: Some(UnknownSpeed {
                prior_sigma: 0.5,
                acceleration_noise: 1e3,
            }),
            ..default
        },
    ] {
        assert!(bad.along(&scenario, 1).is_err(), "{bad:?}");
    }
    let plain = Scenario::paper(0.5);
    assert!(matches!(
        GyroBound::default().along(&plain, 1),
        Err(Error::InvalidSetting {
            name: "sensors.gyro",
            ..
        })
    ));
}
