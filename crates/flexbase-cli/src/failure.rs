//! [`Failure`]: why a command failed, which decides the exit code.

/// A failed command: bad input (exit code 2) or a run that failed (exit code 1).
#[derive(Debug)]
pub enum Failure {
    /// The arguments, a file or the model is wrong; the user must change the input.
    Input(anyhow::Error),
    /// The input was accepted but the computation failed.
    Run(anyhow::Error),
}

impl Failure {
    /// A bad-input failure with a message.
    pub fn input(message: impl std::fmt::Display) -> Self {
        Failure::Input(anyhow::anyhow!("{message}"))
    }

    /// A failed-run failure with a message.
    pub fn run(message: impl std::fmt::Display) -> Self {
        Failure::Run(anyhow::anyhow!("{message}"))
    }

    /// The process exit code: 2 for bad input, 1 for a failed run.
    pub fn exit_code(&self) -> u8 {
        match self {
            Failure::Input(_) => 2,
            Failure::Run(_) => 1,
        }
    }

    /// The underlying error with its context chain.
    pub fn error(&self) -> &anyhow::Error {
        match self {
            Failure::Input(e) | Failure::Run(e) => e,
        }
    }
}

/// Errors that are not marked otherwise are failed runs.
impl From<anyhow::Error> for Failure {
    fn from(error: anyhow::Error) -> Self {
        Failure::Run(error)
    }
}

/// Marks the error of a `Result` as bad input, with context.
pub trait InputContext<T> {
    /// Bad input, described by `context` (evaluated only on error).
    fn input_context<C: std::fmt::Display + Send + Sync + 'static>(
        self,
        context: impl FnOnce() -> C,
    ) -> Result<T, Failure>;
}

impl<T, E> InputContext<T> for Result<T, E>
where
    E: std::error::Error + Send + Sync + 'static,
{
    fn input_context<C: std::fmt::Display + Send + Sync + 'static>(
        self,
        context: impl FnOnce() -> C,
    ) -> Result<T, Failure> {
        self.map_err(|e| Failure::Input(anyhow::Error::new(e).context(context())))
    }
}
