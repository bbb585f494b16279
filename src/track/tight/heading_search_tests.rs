use super::*;
use crate::geometry::{Body, paper_layout_sloped};
use crate::track::tight::start::{FitCovariance, FitState, Start};
use crate::track::tight::{TightEkf, TightEkfConfig};
use nalgebra::Vector3;

/// A one-receiver filter's model and a track at (2, 2, 0), heading
/// 0.3 rad, moving at 0.5 m/s.
fn moving_track() -> (System, Track) {
    moving_track_of(TightEkfConfig::default())
}

/// [`moving_track`] for a filter of `config`.
fn moving_track_of(config: TightEkfConfig) -> (System, Track) {
    let body = Body::from_offsets(&[Vector3::zeros()]).unwrap();
    let filter = TightEkf::new(config, &paper_layout_sloped(), body).unwrap();
    let mut x = FitState::zeros();
    (x[X], x[Y], x[PSI], x[crate::track::motion::ALPHA]) = (2.0, 2.0, 0.3, 1.0);
    x[FIRST_OWN] = 0.5;
    let p = FitCovariance::identity() * 1e-4;
    let start = Start {
        x,
        p,
        time: 0.0,
        offset: None,
    };
    let track = Track::from_start(&filter.system, &start, 0.0, false);
    (filter.system, track)
}

fn heading(track: &Track) -> (f64, f64) {
    track.active().unwrap().entry(PSI)
}

#[test]
fn the_hypotheses_go_round_the_circle_from_the_track() {
    let (system, track) = moving_track();
    let mut search = HeadingSearch::new();
    search.seed(&system, &track);
    assert!(search.is_seeded());
    for k in 0..HYPOTHESES {
        let (mean, variance) = heading(search.hypotheses.track(k).unwrap());
        let expected = wrap_angle(0.3 + TAU * k as f64 / HYPOTHESES as f64);
        assert!(wrap_angle(mean - expected).abs() < 1e-12, "{k}: {mean}");
        assert_eq!(variance, SECTOR_VARIANCE);
    }
    assert!((0..HYPOTHESES).all(|k| search.hypotheses.score(k) == Some(0.0)));
}

#[test]
fn the_unlikely_and_the_duplicates_are_dropped() {
    let (system, track) = moving_track();
    let mut search = HeadingSearch::new();
    search.seed(&system, &track);
    // Hypothesis 2 far less likely than the best (0); 1 on 0's course.
    search.hypotheses.set_score(2, -(DROP_BELOW_BEST + 1.0));
    let first = search.hypotheses.track(0).unwrap().clone();
    search.hypotheses.start(1, &first, -1.0);
    let mut main = Track::Lost;
    let found = search.settle(&mut main, 1e-6, false);
    assert!(!found, "six hypotheses left");
    assert_eq!(search.hypotheses.score(1), None, "the duplicate");
    assert_eq!(search.hypotheses.score(2), None, "the unlikely");
    assert_eq!(search.hypotheses.in_use(), HYPOTHESES - 2);
    // Reported: the hypotheses' position (all at the best's here), the
    // heading unknown.
    assert_eq!(
        main.active().unwrap().entry(X),
        search.hypotheses.active(0).unwrap().entry(X)
    );
    assert!(heading(&main).1 > 1.0);
}

/// While hypotheses on different courses are alive, the position
/// reported is their mixture's: between them by their likelihoods, and
/// its variance holds their spread.
#[test]
fn the_reported_position_is_the_hypotheses_mixture() {
    let (system, track) = moving_track();
    let mut search = HeadingSearch::new();
    search.seed(&system, &track);
    for k in 2..HYPOTHESES {
        search.hypotheses.drop_member(k);
    }
    // Hypothesis 1 run 0.1 m ahead in x, and e times less likely.
    let (x, variance) = search.hypotheses.active(0).unwrap().entry(X);
    let ahead = search.hypotheses.active_mut(1).unwrap();
    ahead.set_entry(X, x + 0.1, variance);
    search.hypotheses.set_score(1, -1.0);
    let mut main = Track::Lost;
    search.report(&mut main);
    let (mean, reported) = main.active().unwrap().entry(X);
    let w = (-1.0f64).exp() / (1.0 + (-1.0f64).exp());
    assert!((mean - (x + 0.1 * w)).abs() < 1e-12, "{mean}");
    let spread = w * (1.0 - w) * 0.01;
    assert!((reported - (variance + spread)).abs() < 1e-12, "{reported}");
    assert!(heading(&main).1 > 1.0, "the heading unknown");
    assert!(main.active().unwrap().covariance_is_sound());
}

#[test]
fn the_search_ends_with_one_hypothesis_that_knows_its_heading() {
    let (system, track) = moving_track();
    let mut search = HeadingSearch::new();
    search.seed(&system, &track);
    for k in 1..HYPOTHESES {
        search.hypotheses.set_score(k, -100.0);
    }
    let mut main = Track::Lost;
    // Its heading variance (22.5° as σ) is not yet below the bound.
    assert!(!search.settle(&mut main, 0.01, false));
    search
        .hypotheses
        .active_mut(0)
        .unwrap()
        .set_heading(0.3, 1e-4);
    assert!(search.settle(&mut main, 0.01, false));
    assert!(!search.is_seeded());
    assert_eq!(heading(&main), (0.3, 1e-4));
}

/// The hypotheses hold the wheels' yaw-rate scale fixed, and the
/// track gets it back as it was when the search ends.
#[test]
fn the_hypotheses_do_not_learn_the_yaw_rate_scale() {
    let config = TightEkfConfig {
        odometry: Some(crate::track::OdometrySettings::default()),
        ..TightEkfConfig::default()
    };
    let (system, mut track) = moving_track_of(config);
    let slot = system.layout.slots.slot(StateKind::YawRateScale).unwrap();
    track.active_mut().unwrap().set_entry(slot, 0.05, 0.01);
    let mut search = HeadingSearch::new();
    search.seed(&system, &track);
    for k in 0..HYPOTHESES {
        let hypothesis = search.hypotheses.active(k).unwrap();
        assert_eq!(hypothesis.entry(slot), (0.05, 0.0));
    }
    // What a hypothesis came to believe of it is not kept.
    let first = search.hypotheses.active_mut(0).unwrap();
    first.set_entry(slot, -0.3, 1e-4);
    first.set_heading(0.3, 1e-4);
    for k in 1..HYPOTHESES {
        search.hypotheses.set_score(k, -100.0);
    }
    let mut main = Track::Lost;
    assert!(search.settle(&mut main, 0.01, false));
    assert_eq!(main.active().unwrap().entry(slot), (0.05, 0.01));
}

#[test]
fn a_course_driven_backwards_is_turned_round_without_odometry() {
    let (system, track) = moving_track();
    let mut search = HeadingSearch::new();
    search.seed(&system, &track);
    // Hypothesis 4 (heading 0.3 + π) reversed: the same course as 0.
    let first = search.hypotheses.track(0).unwrap().clone();
    search.hypotheses.start(4, &first, -0.5);
    search.hypotheses.active_mut(4).unwrap().reverse_course();
    let mut main = Track::Lost;
    search.settle(&mut main, 1e-6, false);
    assert!(
        search.hypotheses.score(4).is_some(),
        "kept: the speed's sign is measured"
    );
    search.settle(&mut main, 1e-6, true);
    assert_eq!(
        search.hypotheses.score(4),
        None,
        "turned round, then one course with 0"
    );
}
