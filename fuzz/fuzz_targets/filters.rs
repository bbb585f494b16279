//! The filters and smoothers over arbitrary settings and input streams:
//! settings are accepted or refused; every step is `Ok` or `Err`, never a
//! panic, and leaves a finite state with a sound covariance; the
//! smoothers give finite estimates in time order or an error.
#![no_main]

use arbitrary::Unstructured;
use libfuzzer_sys::fuzz_target;
use usat::nalgebra::DMatrix;
use usat::sim::Scenario;
use usat::track::{
    CovarianceUpdate, GyroSettings, MotionMix, MotionModel, OdometrySettings, PairBiasSettings, smooth,
    smooth_states,
};
use usat::{Estimator, PaperEkf, PaperEkfConfig, TightEkf, TightEkfConfig};
use usat_fuzz::{assert_finite, assert_sound, decade, events, inputs, number};

fuzz_target!(|data: &[u8]| {
    let _ = run(&mut Unstructured::new(data));
});

fn tight_config(u: &mut Unstructured) -> arbitrary::Result<TightEkfConfig> {
    let d = TightEkfConfig::default();
    let motion = *u.choose(&[
        MotionModel::ConstantTurnRate,
        MotionModel::Straight,
        MotionModel::Holonomic,
        MotionModel::Sideslip,
        MotionModel::ConstantAcceleration,
    ])?;
    Ok(TightEkfConfig {
        range_sigma: decade(u, -12, 1)?,
        speed_of_sound: if u.arbitrary()? {
            d.speed_of_sound
        } else {
            decade(u, -1, 10)?
        },
        motion,
        acceleration_noise: decade(u, -6, 2)?,
        yaw_acceleration_noise: decade(u, -6, 2)?,
        heading_noise: decade(u, -6, 2)?,
        position_noise: decade(u, -6, 2)?,
        vertical_noise: decade(u, -6, 2)?,
        alpha_noise: decade(u, -6, 2)?,
        known_height: if u.ratio(1, 4)? {
            Some(number(u, -1.0, 1.0)?)
        } else {
            None
        },
        estimate_alpha: u.arbitrary()?,
        gate: if u.ratio(1, 4)? {
            None
        } else {
            Some(decade(u, -1, 4)?)
        },
        huber: if u.ratio(1, 4)? {
            Some(decade(u, -1, 1)?)
        } else {
            None
        },
        max_gap: decade(u, -2, 4)?,
        stationary_start: u.arbitrary()?,
        pair_bias: if u.ratio(1, 4)? {
            Some(PairBiasSettings {
                sigma: decade(u, -4, 0)?,
                correlation_time: decade(u, -1, 3)?,
            })
        } else {
            None
        },
        gyro: if u.ratio(1, 3)? {
            Some(GyroSettings::default())
        } else {
            None
        },
        odometry: if u.ratio(1, 3)? {
            Some(OdometrySettings::default())
        } else {
            None
        },
        max_delay: if u.ratio(1, 4)? {
            number(u, 0.0, 0.5)?
        } else {
            0.0
        },
        covariance_update: if u.arbitrary()? {
            CovarianceUpdate::Joseph
        } else {
            CovarianceUpdate::Standard
        },
        motion_mix: if u.ratio(1, 4)? {
            None
        } else {
            Some(MotionMix {
                smooth_ratio: decade(u, -4, -1)?,
                mean_sojourn: decade(u, -3, 3)?,
            })
        },
        ..d
    })
}

fn run(u: &mut Unstructured) -> arbitrary::Result<()> {
    // A body of one receiver in one run of three: its heading search.
    let scenario = if u.ratio(1, 3)? {
        usat::sim::cases::one_receiver(Scenario::paper(0.5))
    } else {
        Scenario::paper(0.5)
    };
    let (transmitters, body) = (&scenario.transmitters, scenario.body.clone());
    // Simulated firings first (so the filters start), then anything.
    let simulated: Vec<_> = scenario
        .simulate(u.arbitrary()?)
        .expect("valid")
        .take(u.int_in_range(0..=40)?)
        .map(|f| f.event)
        .collect();
    let mut stream = simulated.clone();
    let mut tail = events(u, transmitters.len(), body.receiver_count())?;
    let offset = stream.last().map_or(0.0, |e| e.emitted_at());
    stream.extend(tail.drain(..).filter_map(|e| {
        let mut moved = usat::MeasurementEvent::new(
            offset + e.emitted_at().abs(),
            e.transmitter(),
            e.receiver_count(),
        )
        .ok()?;
        for (j, r) in e.ranges().iter().enumerate() {
            if let Some(d) = r {
                moved.set_range(j, *d).ok()?;
            }
        }
        Some(moved)
    }));
    let inputs = inputs(u, &stream)?;
    if let Some(path) = std::env::var_os("USAT_FUZZ_DUMP") {
        let ids: Vec<u32> = (1..=transmitters.len() as u32).collect();
        let receivers: Vec<u32> = (1..=body.receiver_count() as u32).collect();
        let model = usat::RangeEquation::new(299_792_458.0, 0.0).unwrap();
        let mut out = std::fs::File::create(path).unwrap();
        usat::replay::write_arrivals(&stream, &ids, &receivers, &model, &mut out).unwrap();
    }
    let config = tight_config(u)?;
    if std::env::var_os("USAT_FUZZ_DEBUG").is_some() {
        eprintln!("{config:?}");
    }
    if let Ok(mut filter) = TightEkf::new(config, transmitters, body.clone()) {
        for input in &inputs {
            let pushed = filter.push(input);
            if std::env::var_os("USAT_FUZZ_DEBUG").is_some() {
                eprintln!("{input:?} -> {pushed:?} restarts {}", filter.restarts());
            }
            if let Some(state) = filter.state() {
                assert_finite(state.mean.iter(), "tight mean");
                assert_sound(&state.covariance, "tight covariance");
            }
            let _ = filter.pose_at(input.time() + number(u, 0.0, 1.0)?);
        }
        if u.arbitrary()? {
            if let Ok(smoothed) = smooth(&stream, || {
                TightEkf::new(config, transmitters, body.clone())
            }) {
                check_smoothed(&smoothed);
            }
            let radio = TightEkfConfig {
                speed_of_sound: 299_792_458.0,
                estimate_alpha: false,
                ..config
            };
            if let Ok(smoothed) =
                smooth_states(&stream, || TightEkf::new(radio, transmitters, body.clone()))
            {
                check_smoothed(&smoothed);
            }
        }
    }
    let d = PaperEkfConfig::default();
    let paper = PaperEkfConfig {
        process: usat::track::PaperProcessNoise {
            position: decade(u, -6, 1)?,
            heading: decade(u, -6, 0)?,
            alpha: decade(u, -8, 0)?,
            speed: decade(u, -6, 2)?,
        },
        gate: if u.arbitrary()? {
            None
        } else {
            Some(decade(u, -1, 4)?)
        },
        max_gap: decade(u, -2, 4)?,
        covariance_update: if u.arbitrary()? {
            CovarianceUpdate::Joseph
        } else {
            CovarianceUpdate::Standard
        },
        ..d.with_firing_interval(scenario.firing_interval)
    };
    if let Ok(mut filter) = PaperEkf::new(paper, transmitters, body.clone()) {
        for input in &inputs {
            let _ = filter.push(input);
            if let Some((x, p)) = filter.state() {
                assert_finite(x.iter(), "paper mean");
                assert_sound(
                    &DMatrix::from_fn(6, 6, |i, j| p[(i, j)]),
                    "paper covariance",
                );
            }
        }
    }
    Ok(())
}

fn check_smoothed(smoothed: &usat::track::Smoothed) {
    if std::env::var_os("USAT_FUZZ_DEBUG").is_some() {
        for e in &smoothed.estimates {
            if !e.pose.position.x.is_finite() {
                eprintln!("bad: {e:?}");
            }
        }
        eprintln!("smoothed {} estimates", smoothed.estimates.len());
    }
    for pair in smoothed.estimates.windows(2) {
        assert!(
            pair[0].time < pair[1].time,
            "out of order: {:?} {:?}",
            pair[0].time,
            pair[1].time
        );
    }
    for e in &smoothed.estimates {
        assert_finite(e.pose.position.coords.iter(), "smoothed");
        if let Some(c) = e.covariance {
            assert_sound(
                &DMatrix::from_fn(4, 4, |i, j| c[(i, j)]),
                "smoothed covariance",
            );
        }
    }
}
