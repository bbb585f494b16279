//! Why a command failed, and the exit code a script sees for it.

use std::fmt;
use std::process::ExitCode;

/// A failed command: what went wrong, and where.
#[derive(Debug)]
pub enum Failure {
    /// A file could not be read or written (exit code 3).
    Io { path: String, error: std::io::Error },
    /// A file was read but its content refused (exit code 4).
    Content { path: String, error: usat::Error },
    /// A file was read but holds nothing a command can use (exit code 4).
    Unusable { path: String, why: String },
    /// The estimation or simulation itself failed (exit code 1).
    Run(String),
}

impl Failure {
    /// The process exit code: 1 run, 3 I/O, 4 content (2 is clap's usage
    /// error).
    pub fn exit_code(&self) -> ExitCode {
        ExitCode::from(match self {
            Failure::Run(_) => 1,
            Failure::Io { .. } => 3,
            Failure::Content { .. } | Failure::Unusable { .. } => 4,
        })
    }

    /// A closure that labels a content error with its file.
    pub fn content(path: &str) -> impl Fn(usat::Error) -> Failure + '_ {
        move |error| Failure::Content {
            path: path.to_owned(),
            error,
        }
    }

    /// A closure that labels an I/O error with its file.
    pub fn io(path: &str) -> impl Fn(std::io::Error) -> Failure + '_ {
        move |error| Failure::Io {
            path: path.to_owned(),
            error,
        }
    }
}

impl From<usat::Error> for Failure {
    fn from(error: usat::Error) -> Self {
        Failure::Run(error.to_string())
    }
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Failure::Io { path, error } => write!(f, "{path}: {error}"),
            Failure::Content { path, error } => write!(f, "{path}: {error}"),
            Failure::Unusable { path, why } => write!(f, "{path}: {why}"),
            Failure::Run(message) => f.write_str(message),
        }
    }
}

/// The text of a file, or an I/O failure naming it.
pub fn read(path: &str) -> Result<String, Failure> {
    std::fs::read_to_string(path).map_err(Failure::io(path))
}

/// A buffered writer on a new file, or an I/O failure naming it.
pub fn create(path: &str) -> Result<std::io::BufWriter<std::fs::File>, Failure> {
    std::fs::File::create(path)
        .map(std::io::BufWriter::new)
        .map_err(Failure::io(path))
}

/// The setup file, read and checked.
pub fn setup(path: &str) -> Result<usat::setup::Setup, Failure> {
    usat::setup::Setup::from_toml(&read(path)?).map_err(Failure::content(path))
}
