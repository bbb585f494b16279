//! The setup files' own tests.
use super::*;

const PAPER: &str = include_str!("../../data/sample/setup.toml");

#[test]
fn a_sensors_section_configures_the_filter_and_the_simulation() {
    let text = format!(
        "{PAPER}\n[sensors.gyro]\nrate_hz = 200.0\n\n[sensors.odometry]\nspeed_scale = 0.03\n"
    );
    let setup = Setup::from_toml(&text).unwrap();
    let config = setup.tight_config().unwrap();
    assert_eq!(config.gyro.unwrap().sample_rate, 200.0);
    assert_eq!(
        config.odometry.unwrap(),
        crate::track::OdometrySettings::default()
    );
    #[cfg(feature = "sim")]
    {
        let scenario = setup.scenario().unwrap().unwrap();
        assert_eq!(scenario.sensors.odometry.unwrap().speed_scale, 0.03);
        assert_eq!(scenario.sensors.gyro.unwrap().rate, 200.0);
    }
    let typo = format!("{PAPER}\n[sensors.gyro]\nrate = 200.0\n");
    assert!(Setup::from_toml(&typo).is_err(), "unknown keys are refused");
    let bad = format!("{PAPER}\n[sensors.gyro]\nnoise_density = -1.0\n");
    assert!(Setup::from_toml(&bad).is_err(), "bad values are refused");
}

#[test]
fn the_filter_section_turns_rest_detection_off() {
    assert!(
        Setup::from_toml(PAPER)
            .unwrap()
            .tight_config()
            .unwrap()
            .detect_rest
    );
    let text = PAPER.replacen("[filter]\n", "[filter]\ndetect_rest = false\n", 1);
    assert_ne!(text, PAPER, "the sample has a [filter] section");
    let config = Setup::from_toml(&text).unwrap().tight_config().unwrap();
    assert!(!config.detect_rest);
}

#[cfg(feature = "sim")]
#[test]
fn sample_setup_is_the_paper_scenario() {
    let setup = Setup::from_toml(PAPER).unwrap();
    let scenario = setup.scenario().unwrap().unwrap();
    assert_eq!(
        scenario.transmitters,
        crate::geometry::paper_layout_sloped().to_vec()
    );
    assert_eq!(scenario.body, Body::paper());
    let again = Setup::from_toml(&setup.to_toml().unwrap()).unwrap();
    assert_eq!(again, setup);
}

#[test]
fn errors_name_the_line() {
    let bad = "firing_interval_s = 0.06\n[[transmitter]]\nid = 1\nposition = [0.0, 0.0]\n";
    match Setup::from_toml(bad) {
        Err(Error::Parse { line, .. }) => assert_eq!(line, 4),
        other => panic!("{other:?}"),
    }
    // A value the TOML reader takes but the setup refuses, at its line.
    for value in ["inf", "nan", "-inf"] {
        let text = PAPER.replacen(
            "[filter]\n",
            &format!("[filter]\nknown_height_m = {value}\n"),
            1,
        );
        let line = 1 + text
            .lines()
            .position(|l| l.starts_with("known_height_m"))
            .unwrap();
        match Setup::from_toml(&text) {
            Err(Error::Parse { line: at, message }) => {
                assert_eq!(at, line, "{message}");
                assert!(message.contains("known_height_m"), "{message}");
            }
            other => panic!("known_height_m = {value}: {other:?}"),
        }
    }
    // A key of two sections is found in the section refused, whichever
    // comes first in the file.
    let text = "[simulation]\nrange_sigma_m = 0.006\n\n[filter]\nrange_sigma_m = -1.0\n";
    let refused = Error::InvalidSetting {
        name: "filter.range_sigma_m",
        value: -1.0,
    };
    assert!(matches!(
        at_its_line(text, refused),
        Error::Parse { line: 5, .. }
    ));
    let dup = "firing_interval_s = 0.06\n[[transmitter]]\nid = 1\nposition = [0,0,2]\n[[transmitter]]\nid = 1\nposition = [1,0,2]\n[[receiver]]\nid = 1\noffset = [0,0,0]\n";
    assert_eq!(
        Setup::from_toml(dup),
        Err(Error::DuplicateId {
            kind: "transmitter",
            id: 1
        })
    );
}
