//! Pseudo-terminals that stand in for the boards' Bluetooth serial ports.
//!
//! Each virtual board owns the master side of a pty; the host opens the slave side by path,
//! exactly as it opens `/dev/rfcomm0` or a USB-serial adapter. A pty's `/dev/pts/N` number
//! changes each time one is created, so every board also has a stable symlink
//! (`<dir>/board<N>`) that is re-pointed when the port "comes back" after a disconnect — as a
//! udev rule gives a real Bluetooth port a stable name.

use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use std::fs::File;
use std::io::{ErrorKind, Read, Write};
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};

/// Why a pty could not be made or used.
#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    /// The operating system refused to open or configure a pty.
    #[error("pty: {0}")]
    Sys(#[from] nix::Error),
    /// Creating the stable symlink failed.
    #[error("pty link {path}: {source}")]
    Link {
        /// The symlink's path.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
}

/// The board side of one virtual serial port.
#[derive(Debug)]
pub struct PtyPort {
    master: File,
    // Held open so the master never sees a hang-up while no host has the port open, and so
    // the line settings chosen here survive.
    _slave: OwnedFd,
    pts_path: PathBuf,
    link_path: Option<PathBuf>,
}

impl PtyPort {
    /// Opens a new pty in raw mode with a non-blocking master. With `link_path`, creates (or
    /// re-points) a symlink there to the slave device.
    pub fn open(link_path: Option<&Path>) -> Result<Self, PtyError> {
        let pty = nix::pty::openpty(None, None)?;
        let mut termios = tcgetattr(&pty.slave)?;
        cfmakeraw(&mut termios);
        tcsetattr(&pty.slave, SetArg::TCSANOW, &termios)?;
        let flags = OFlag::from_bits_truncate(fcntl(&pty.master, FcntlArg::F_GETFL)?);
        fcntl(&pty.master, FcntlArg::F_SETFL(flags | OFlag::O_NONBLOCK))?;
        let pts_path = nix::unistd::ttyname(&pty.slave)?;
        if let Some(link) = link_path {
            relink(&pts_path, link)?;
        }
        Ok(Self {
            master: File::from(pty.master),
            _slave: pty.slave,
            pts_path,
            link_path: link_path.map(Path::to_path_buf),
        })
    }

    /// The slave device, e.g. `/dev/pts/7`.
    pub fn pts_path(&self) -> &Path {
        &self.pts_path
    }

    /// The path a host should open: the stable symlink if there is one, else the device.
    pub fn host_path(&self) -> &Path {
        self.link_path.as_deref().unwrap_or(&self.pts_path)
    }

    /// Writes as much of `bytes` as the pty buffer takes without blocking; returns how many
    /// bytes went in. A full buffer (nobody reading) drops the rest, as a radio link would.
    pub fn write_nonblocking(&mut self, bytes: &[u8]) -> usize {
        let mut written = 0;
        while written < bytes.len() {
            match self.master.write(&bytes[written..]) {
                Ok(0) => break,
                Ok(n) => written += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => break,
            }
        }
        written
    }

    /// Reads whatever the host has sent (commands), without blocking.
    pub fn read_nonblocking(&mut self, buf: &mut [u8]) -> usize {
        loop {
            match self.master.read(buf) {
                Ok(n) => return n,
                Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                Err(_) => return 0,
            }
        }
    }

    /// Closes the port (the device disappears) and removes its symlink: a vanished port.
    pub fn vanish(self) {
        if let Some(link) = &self.link_path {
            let _ = std::fs::remove_file(link);
        }
    }
}

/// Points `link` at `target`, replacing an existing link atomically.
fn relink(target: &Path, link: &Path) -> Result<(), PtyError> {
    let tmp = link.with_extension("tmp-link");
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp)
        .and_then(|()| std::fs::rename(&tmp, link))
        .map_err(|source| PtyError::Link {
            path: link.to_path_buf(),
            source,
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Read;
    use std::os::unix::fs::OpenOptionsExt;

    #[test]
    fn bytes_written_on_the_master_are_read_on_the_slave() {
        let dir = std::env::temp_dir().join(format!("ubk-pty-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let link = dir.join("board0");
        let mut port = PtyPort::open(Some(&link)).unwrap();
        let mut slave = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .custom_flags(libc_o_noctty())
            .open(port.host_path())
            .unwrap();
        assert_eq!(port.write_nonblocking(&[0, 1, 2, 0xFF]), 4);
        let mut buf = [0u8; 4];
        slave.read_exact(&mut buf).unwrap();
        assert_eq!(buf, [0, 1, 2, 0xFF]);
        slave.write_all(b"cmd").unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let mut got = [0u8; 8];
        assert_eq!(port.read_nonblocking(&mut got), 3);
        port.vanish();
        assert!(!link.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    fn libc_o_noctty() -> i32 {
        OFlag::O_NOCTTY.bits()
    }
}
