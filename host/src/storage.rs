//! The ECU's non-volatile records on a host: one file per block, in a
//! folder given by `--storage` or, by default, the user's state folder
//! ([`default_dir`]): never the working directory.
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;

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
            Block::Diagnostic => "diagnostic.bin",
            Block::SecOc => "secoc.bin",
        })
    }
}

/// A [`FileStorage`] written off the control loop, as an AUTOSAR NvM
/// queues its write jobs for a background task: [`Storage::write`] hands
/// the record to a writer thread and returns, so that a durable write
/// (two `fsync`s: 9 ms median, 30 ms at worst on tmpfs in the emulated
/// machine of ci/vcan-vm under `SCHED_FIFO`) never delays the 10 ms task.
/// Written in the task, it did: the late steps let the input supervision
/// set and heal DTCs, each change another write (406 in 75 s), and the
/// ECU stayed in SAFE. The thread writes the
/// latest record of each block (a newer one queued behind an older one
/// replaces it), and [`Drop`] waits for what is queued: a record stored
/// before the ECU stops is on the disk when it has stopped. A read sees a
/// record queued and not yet written.
pub struct QueuedStorage {
    files: FileStorage,
    queued: [Option<Vec<u8>>; Block::ALL.len()],
    jobs: Option<mpsc::Sender<(Block, Vec<u8>)>>,
    writer: Option<JoinHandle<()>>,
}

fn slot(b: Block) -> usize {
    b.index()
}

impl QueuedStorage {
    /// Records in `dir`, written by a thread of their own; a write that
    /// fails is reported on stderr by that thread, naming the file.
    pub fn new(dir: PathBuf) -> Self {
        let (jobs, queue) = mpsc::channel::<(Block, Vec<u8>)>();
        let files = FileStorage(dir.clone());
        let writer = std::thread::spawn(move || {
            // records are not real-time: this thread never takes the CPU
            // from the 10 ms task of a process run under --rt-priority
            crate::pacing::run_this_thread_as_ordinary();
            let files = FileStorage(dir);
            while let Ok(first) = queue.recv() {
                // the latest record of each block among those waiting
                let mut latest: [Option<Vec<u8>>; Block::ALL.len()] = Default::default();
                for (b, data) in std::iter::once(first).chain(queue.try_iter()) {
                    latest[slot(b)] = Some(data);
                }
                for (b, data) in Block::ALL.into_iter().zip(latest) {
                    if let Some(data) = data {
                        let path = files.path(b);
                        if let Err(e) = write_durably(&path, &data) {
                            eprintln!("hev ecu: cannot store {}: {e}", path.display());
                        }
                    }
                }
            }
        });
        QueuedStorage { files, queued: Default::default(), jobs: Some(jobs), writer: Some(writer) }
    }
}

impl Storage for QueuedStorage {
    fn read(&mut self, b: Block, buf: &mut [u8]) -> Result<usize, StorageError> {
        match &self.queued[slot(b)] {
            Some(data) => {
                buf.get_mut(..data.len()).ok_or(StorageError::TooLarge)?.copy_from_slice(data);
                Ok(data.len())
            }
            None => self.files.read(b, buf),
        }
    }

    fn write(&mut self, b: Block, data: &[u8]) -> Result<(), StorageError> {
        let jobs = self.jobs.as_ref().ok_or(StorageError::Device)?;
        // the writer ends only when this sender is dropped, or by a panic
        jobs.send((b, data.to_vec())).map_err(|_| StorageError::Device)?;
        self.queued[slot(b)] = Some(data.to_vec());
        Ok(())
    }
}

impl Drop for QueuedStorage {
    fn drop(&mut self) {
        drop(self.jobs.take());
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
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

/// SecOC's provisioning (#31), as an end-of-line tool writes the keys: the
/// SecOC record in `dir` with `keys`. The trip counter goes on from the
/// stored record if its keys are these (a replay across the provisioning
/// must still fail), and starts at 0 with new keys (nothing under them was
/// ever sent). Returns the trip the record holds. The write is durable
/// ([`FileStorage`]) before the ECU starts.
pub fn provision_secoc(dir: &std::path::Path, keys: &hev_protocol::secured::RigKeys) -> Result<u16, crate::HostError> {
    use hev_ecu::secure::{SECOC_RECORD_VERSION, SecOcRecord};
    use hev_ecu::storage::{load, store};
    let err = |e: hev_ecu::storage::RecordError| crate::HostError::Storage {
        path: dir.join("secoc.bin"),
        source: std::io::Error::other(format!("the SecOC record: {e:?}")),
    };
    std::fs::create_dir_all(dir).map_err(|source| crate::HostError::Storage { path: dir.to_path_buf(), source })?;
    let mut s = FileStorage(dir.to_path_buf());
    let trip = match load::<_, SecOcRecord>(&mut s, Block::SecOc, SECOC_RECORD_VERSION) {
        Ok(r) if r.keys() == *keys => r.trip,
        _ => 0,
    };
    store(&mut s, Block::SecOc, SECOC_RECORD_VERSION, &SecOcRecord::new(keys, trip)).map_err(err)?;
    Ok(trip)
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
    fn queued_records_are_read_back_at_once_and_on_the_disk_once_dropped() {
        let dir = std::env::temp_dir().join(format!("hev-queued-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut q = QueuedStorage::new(dir.clone());
        let mut buf = [0u8; 16];
        assert_eq!(q.read(Block::FaultMemory, &mut buf), Err(StorageError::Empty));
        for k in 0..50u8 {
            q.write(Block::FaultMemory, &[b'H', b'V', 1, 0, k]).unwrap();
            // a read sees the record queued, written or not
            assert_eq!(q.read(Block::FaultMemory, &mut buf), Ok(5));
            assert_eq!(buf[4], k);
        }
        q.write(Block::Calibration, b"cal").unwrap();
        drop(q);
        // the last of each block, on the disk, and no temporary file left
        assert_eq!(std::fs::read(dir.join("faults.bin")).unwrap(), [b'H', b'V', 1, 0, 49]);
        assert_eq!(std::fs::read(dir.join("calibration.bin")).unwrap(), b"cal");
        let mut names: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name()).collect();
        names.sort();
        assert_eq!(names, ["calibration.bin", "faults.bin"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_queued_write_does_no_io_in_the_caller() {
        // a folder that does not exist: the write fails, in the writer
        // thread (which says so on stderr), not in the 10 ms task
        let mut q = QueuedStorage::new(PathBuf::from("/nonexistent/hev-records"));
        assert_eq!(q.write(Block::FaultMemory, b"HV\x01\x00"), Ok(()));
        let mut buf = [0u8; 8];
        assert_eq!(q.read(Block::FaultMemory, &mut buf), Ok(4));
        drop(q);
        assert!(!Path::new("/nonexistent/hev-records").exists());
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
