//! Draws a track file (as `track --out` writes it) over the room from
//! above, with the truth and the position error over time if given.
//!
//! ```text
//! cargo run --release --example plot_track -- --setup data/sample/setup.toml \
//!     --track track.csv [--truth data/sample/truth.csv] --out data/sample/track.svg
//! ```

use plotters::prelude::*;
use usat::replay::{read_track, read_truth, truth_at};
use usat::setup::Setup;
use usat::{Pose, Transmitter};

type Rows = Vec<(f64, Pose)>;

fn main() {
    if let Err(message) = run() {
        eprintln!(
            "{message}\nusage: plot_track --setup S.toml --track T.csv [--truth R.csv] --out P.svg"
        );
        std::process::exit(1);
    }
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    let (mut setup, mut track, mut truth, mut out) = (None, None, None, None);
    let mut args = std::env::args().skip(1);
    while let (Some(flag), Some(value)) = (args.next(), args.next()) {
        let text = || std::fs::read_to_string(&value).map_err(|e| format!("{value}: {e}"));
        match flag.as_str() {
            "--setup" => setup = Some(Setup::from_toml(&text()?)?),
            "--track" => track = Some(read_track(&text()?).0),
            "--truth" => truth = Some(read_truth(&text()?).0),
            "--out" => out = Some(value),
            _ => return Err(format!("unknown option {flag}").into()),
        }
    }
    let (Some(setup), Some(track), Some(out)) = (setup, track, out) else {
        return Err("--setup, --track and --out are needed".into());
    };
    plot(
        &out,
        &setup.transmitters(),
        &track,
        &truth.unwrap_or_default(),
    )?;
    println!("plot -> {out}");
    Ok(())
}

fn plot(
    path: &str,
    transmitters: &[Transmitter],
    track: &Rows,
    truth: &Rows,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (900, 1000)).into_drawing_area();
    root.fill(&WHITE)?;
    let (top, bottom) = root.split_vertically(680);
    let span = |values: &mut dyn Iterator<Item = f64>| {
        values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        })
    };
    let (x0, x1) = span(&mut transmitters.iter().map(|t| t.position.x));
    let (y0, y1) = span(&mut transmitters.iter().map(|t| t.position.y));
    let mut room = ChartBuilder::on(&top)
        .caption("Room from above", ("sans-serif", 22))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((x0 - 0.5)..(x1 + 0.5), (y0 - 0.5)..(y1 + 0.5))?;
    room.configure_mesh()
        .x_desc("x [m]")
        .y_desc("y [m]")
        .draw()?;
    let marker = |(x, y): (f64, f64)| TriangleMarker::new((x, y), 9, RED.filled());
    room.draw_series(
        transmitters
            .iter()
            .map(|t| marker((t.position.x, t.position.y))),
    )?
    .label("transmitters")
    .legend(|(x, y)| TriangleMarker::new((x + 10, y), 6, RED.filled()));
    let path_of = |rows: &Rows| -> Vec<(f64, f64)> {
        rows.iter()
            .map(|(_, p)| (p.position.x, p.position.y))
            .collect()
    };
    for (rows, colour, width, label) in [(truth, BLACK, 2, "truth"), (track, BLUE, 1, "estimate")] {
        if !rows.is_empty() {
            room.draw_series(LineSeries::new(path_of(rows), colour.stroke_width(width)))?
                .label(label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour));
        }
    }
    room.configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    plot_errors(&bottom, track, truth)?;
    root.present()?;
    Ok(())
}

/// The position error over time, where the truth covers the track.
fn plot_errors(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    track: &Rows,
    truth: &Rows,
) -> Result<(), Box<dyn std::error::Error>> {
    let errors: Vec<(f64, f64)> = track
        .iter()
        .filter_map(|(t, p)| {
            truth_at(truth, *t).map(|q| (*t, (p.position - q.position).norm() * 1e3))
        })
        .collect();
    let (Some(first), Some(last)) = (errors.first(), errors.last()) else {
        return Ok(());
    };
    let top_error = errors.iter().map(|e| e.1).fold(1.0, f64::max) * 1.1;
    let mut chart = ChartBuilder::on(area)
        .caption("Position error", ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(first.0..last.0.max(first.0 + 1e-3), 0.0..top_error)?;
    chart
        .configure_mesh()
        .x_desc("time [s]")
        .y_desc("|error| [mm]")
        .draw()?;
    chart.draw_series(LineSeries::new(errors, &BLUE))?;
    Ok(())
}
