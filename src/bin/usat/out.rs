//! Where a command's results go: stdout, or, while `usat report` runs the
//! command as one of its sections, the report's text (progress and
//! diagnostics go to stderr either way).

use std::cell::RefCell;

thread_local! {
    /// The text being captured for a report section, if one is.
    static CAPTURE: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Writes one line of results (see [`outln!`](crate::outln)).
pub fn line(args: std::fmt::Arguments<'_>) {
    let captured = CAPTURE.with(|c| {
        c.borrow_mut().as_mut().map(|text| {
            use std::fmt::Write;
            // Writing to a String cannot fail.
            let _ = writeln!(text, "{args}");
        })
    });
    if captured.is_none() {
        use std::io::Write;
        if let Err(e) = writeln!(std::io::stdout().lock(), "{args}") {
            // A reader that has gone (`usat … | head`) wants no more: end
            // quietly, as a command killed by the closed pipe would.
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            eprintln!("usat: writing the results: {e}");
            std::process::exit(3);
        }
    }
}

/// Runs `section` with its results captured, and returns them.
pub fn capture<T>(section: impl FnOnce() -> T) -> (T, String) {
    CAPTURE.with(|c| *c.borrow_mut() = Some(String::new()));
    let result = section();
    let text = CAPTURE.with(|c| c.borrow_mut().take()).unwrap_or_default();
    (result, text)
}

/// `println!` for results: to stdout, or to the report being written.
#[macro_export]
macro_rules! outln {
    () => {
        $crate::out::line(format_args!(""))
    };
    ($($arg:tt)*) => {
        $crate::out::line(format_args!($($arg)*))
    };
}
