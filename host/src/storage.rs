//! The ECU's non-volatile records on a host: one file per block, in a
//! folder given by `--storage` or, by default, the user's state folder
//! ([`default_dir`]): never the working directory.
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use hev_ecu::storage::{Block, Storage, StorageError};

/// Records in a folder: `calibration.bin`, `faults.bin`. Each is written
/// whole to a temporary file, `fsync`ed, renamed over the old one, and the
/// folder `fsync`ed (the rename made durable): after a crash or a power
/// loss the block is the new record or the old one, never a torn one.
pub struct FileStorage(pub PathBuf);

impl FileStorage {
    fn path(&self, b: Block) -> PathBuf {
        self.0.join(match b {
            Block::Calibration => "calibration.bin",
            Block::FaultMemory => "faults.bin",
        })
    }
}

/// Where `hev ecu` keeps its records by default: `$XDG_STATE_HOME/hev/ecu`,
/// or `~/.local/state/hev/ecu` where `XDG_STATE_HOME` is unset or not
/// absolute (the XDG Base Directory Specification). None without a home.
pub fn default_dir() -> Option<PathBuf> {
    state_home(std::env::var_os("XDG_STATE_HOME"), std::env::var_os("HOME")).map(|d| d.join("hev").join("ecu"))
}

fn state_home(xdg_state_home: Option<std::ffi::OsString>, home: Option<std::ffi::OsString>) -> Option<PathBuf> {
    // the specification: a relative path in the variable is invalid and ignored
    match xdg_state_home.map(PathBuf::from).filter(|p| p.is_absolute()) {
        Some(p) => Some(p),
        None => home.map(PathBuf::from).filter(|p| p.is_absolute()).map(|h| h.join(".local").join("state")),
    }
}

fn write_durably(path: &Path, data: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    let mut f = File::create(&tmp)?;
    f.write_all(data)?;
    f.sync_all()?;
    drop(f);
    std::fs::rename(&tmp, path)?;
    File::open(path.parent().unwrap_or(Path::new(".")))?.sync_all()
}

impl Storage for FileStorage {
    fn read(&mut self, b: Block, buf: &mut [u8]) -> Result<usize, StorageError> {
        match std::fs::read(self.path(b)) {
            Ok(d) if d.len() <= buf.len() => {
                buf[..d.len()].copy_from_slice(&d);
                Ok(d.len())
            }
            Ok(_) => Err(StorageError::TooLarge),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(StorageError::Empty),
            Err(_) => Err(StorageError::Device),
        }
    }

    fn write(&mut self, b: Block, data: &[u8]) -> Result<(), StorageError> {
        write_durably(&self.path(b), data).map_err(|_| StorageError::Device)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_folder_follows_xdg_and_falls_back_to_home() {
        let s = |x: &str| Some(std::ffi::OsString::from(x));
        assert_eq!(state_home(s("/var/state"), s("/home/u")), Some(PathBuf::from("/var/state")));
        assert_eq!(state_home(None, s("/home/u")), Some(PathBuf::from("/home/u/.local/state")));
        // a relative XDG_STATE_HOME is ignored, as the specification says
        assert_eq!(state_home(s("rel/state"), s("/home/u")), Some(PathBuf::from("/home/u/.local/state")));
        assert_eq!(state_home(None, None), None);
        assert_eq!(state_home(None, s("relative")), None);
    }

    #[test]
    fn a_record_written_is_read_back_and_leaves_no_temporary_file() {
        let dir = std::env::temp_dir().join(format!("hev-storage-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut s = FileStorage(dir.clone());
        let mut buf = [0u8; 16];
        assert_eq!(s.read(Block::FaultMemory, &mut buf), Err(StorageError::Empty));
        s.write(Block::FaultMemory, b"HV\x01\x00abcd").unwrap();
        s.write(Block::FaultMemory, b"HV\x01\x00wxyz").unwrap();
        assert_eq!(s.read(Block::FaultMemory, &mut buf), Ok(8));
        assert_eq!(&buf[..8], b"HV\x01\x00wxyz");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("faults.bin")]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
