use usat::sim::cases::{self, ErrorTrace};
use usat::{TightEkf, TightEkfConfig};
fn main() {
    let six =
        usat::setup::Setup::from_toml(include_str!("../data/rooms/six_transmitters_s_path.toml"))
            .unwrap();
    let s_path = six.scenario().unwrap().unwrap();
    let mut arc = s_path.clone();
    arc.trajectory = usat::sim::Trajectory::Arc {
        start: usat::geometry::Pose::new(2.5, 1.5, 0.0, 0.0),
        speed: 0.5,
        yaw_rate: 0.4,
    };
    arc.end_time = 15.0;
    let sc = cases::one_receiver(arc);
    for seed in 1..=3 {
        let trace = ErrorTrace::run(
            &sc,
            seed,
            &mut TightEkf::new(TightEkfConfig::default(), &sc.transmitters, sc.body.clone())
                .unwrap(),
        )
        .unwrap();
        let pts: Vec<String> = trace
            .points
            .iter()
            .filter(|p| p.time > -0.2 && p.time < 0.8)
            .map(|p| {
                format!(
                    "{:.2}:{:.0}/{:.0}",
                    p.time,
                    p.position_error * 1e3,
                    p.heading_error.to_degrees()
                )
            })
            .collect();
        println!("seed {seed}: {}", pts.join(" "));
    }
}
