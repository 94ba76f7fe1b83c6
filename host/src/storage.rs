//! The ECU's non-volatile records on a host: one file per block.
use std::path::PathBuf;

use hev_ecu::storage::{Block, Storage, StorageError};

/// Records in a folder: `calibration.bin`, `faults.bin`, each written
/// whole through a temporary file and a rename (no torn record).
pub struct FileStorage(pub PathBuf);

impl FileStorage {
    fn path(&self, b: Block) -> PathBuf {
        self.0.join(match b {
            Block::Calibration => "calibration.bin",
            Block::FaultMemory => "faults.bin",
        })
    }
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
        let p = self.path(b);
        let tmp = p.with_extension("tmp");
        std::fs::write(&tmp, data).and_then(|_| std::fs::rename(&tmp, &p)).map_err(|_| StorageError::Device)
    }
}
