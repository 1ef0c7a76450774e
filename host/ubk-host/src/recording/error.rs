//! The recording module's error type.

/// What went wrong writing or opening a recording. Damage inside a recording is not an
/// error: the reader reports it in [`super::ReadReport`] and goes on.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecordingError {
    /// The file system refused.
    #[error("recording I/O: {0}")]
    Io(#[from] std::io::Error),
    /// The file does not start with the recording magic.
    #[error("not a ubk recording (bad magic)")]
    NotARecording,
    /// The header record is missing, damaged or malformed.
    #[error("recording header missing or damaged")]
    BadHeader,
    /// The header's format version is not one this reader knows.
    #[error("unsupported recording format version {0}")]
    UnsupportedVersion(u16),
    /// A record would exceed the format's length bound.
    #[error("record too long for the recording format")]
    RecordTooLong,
    /// More than 255 ports in the header.
    #[error("too many ports for one recording (max 255)")]
    TooManyPorts,
}
