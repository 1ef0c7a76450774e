//! File names the tracker writes: never over an existing file (the next free number is
//! taken instead), and always shown as a full path so the user knows where it went.

use std::path::{Path, PathBuf};

/// The extension of recordings, as the CLI and the README use it.
pub const RECORDING_EXTENSION: &str = "ubkrec";

/// Numbered names tried at most before giving up on finding a free one.
const MAX_NUMBER: u32 = 9_999;

/// `path` if nothing exists there, else the first of `stem-2.ext`, `stem-3.ext`, … that is
/// free (a stem that already ends in `-N` counts on from N). `None` if all are taken.
pub fn next_free_path(path: &Path) -> Option<PathBuf> {
    if !exists(path) {
        return Some(path.to_path_buf());
    }
    let stem = path.file_stem()?.to_string_lossy().into_owned();
    let ext = path.extension().map(|e| e.to_string_lossy().into_owned());
    let (base, first) = match stem.rsplit_once('-') {
        Some((b, n)) if !b.is_empty() && n.parse::<u32>().is_ok() => (
            b.to_owned(),
            n.parse::<u32>().unwrap_or(1).saturating_add(1),
        ),
        _ => (stem, 2),
    };
    (first.max(2)..=MAX_NUMBER)
        .map(|n| {
            let name = match &ext {
                Some(e) => format!("{base}-{n}.{e}"),
                None => format!("{base}-{n}"),
            };
            path.with_file_name(name)
        })
        .find(|p| !exists(p))
}

/// True if something (a file, a folder, a dangling link) is at `path`.
fn exists(path: &Path) -> bool {
    path.symlink_metadata().is_ok()
}

/// `path` made absolute against the working directory, for display (unchanged if that
/// fails).
pub fn absolute(path: &Path) -> PathBuf {
    std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn taken_names_get_the_next_number() {
        let dir = std::env::temp_dir().join(format!("ubk-tracker-files-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let first = dir.join("session.ubkrec");
        assert_eq!(next_free_path(&first), Some(first.clone()));
        std::fs::write(&first, b"x").unwrap();
        let second = next_free_path(&first).unwrap();
        assert_eq!(second, dir.join("session-2.ubkrec"));
        std::fs::write(&second, b"x").unwrap();
        assert_eq!(next_free_path(&first), Some(dir.join("session-3.ubkrec")));
        assert_eq!(next_free_path(&second), Some(dir.join("session-3.ubkrec")));
        let plain = dir.join("notes");
        std::fs::write(&plain, b"x").unwrap();
        assert_eq!(next_free_path(&plain), Some(dir.join("notes-2")));
        assert!(absolute(Path::new("a.csv")).is_absolute());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
