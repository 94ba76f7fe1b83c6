//! SecOC key files (#31): a rig's three AES-128 keys (one per sender: the
//! driver, the ECU, the plant), as a provisioning tool keeps them. Never in
//! the DBC, a trace or a log: nothing here prints a key, and a new file is
//! made readable by its owner only.
//!
//! ```toml
//! # hev keys new: SecOC keys of one rig (AES-128, hex). Keep it secret.
//! driver = "00112233445566778899aabbccddeeff"
//! ecu = "..."
//! plant = "..."
//! ```
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use hev_protocol::secoc::Key;
use hev_protocol::secured::RigKeys;

/// Why a key file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum KeyFileError {
    /// Reading or writing it failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not a key file: what is wrong with it (never its contents).
    #[error("{path}: {what}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    driver: String,
    ecu: String,
    plant: String,
}

/// A key from 32 hex digits.
fn key(name: &str, hex: &str) -> Result<Key, String> {
    let hex = hex.trim();
    if hex.len() != 32 || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(format!("{name}: a key is 32 hex digits (16 bytes), this is {} characters", hex.len()));
    }
    let mut k = [0u8; 16];
    for (i, b) in k.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|e| format!("{name}: {e}"))?;
    }
    Ok(k)
}

/// Reads a key file.
pub fn load(path: &Path) -> Result<RigKeys, KeyFileError> {
    let invalid = |what: String| KeyFileError::Invalid { path: path.to_path_buf(), what };
    let text = std::fs::read_to_string(path).map_err(|source| KeyFileError::Io { path: path.to_path_buf(), source })?;
    // toml's message may quote the line: a key's digits would be in it
    let f: File = toml::from_str(&text)
        .map_err(|e| invalid(format!("not a key file (driver, ecu, plant: 32 hex digits each): {}", e.message())))?;
    let keys = RigKeys {
        driver: key("driver", &f.driver).map_err(invalid)?,
        ecu: key("ecu", &f.ecu).map_err(invalid)?,
        plant: key("plant", &f.plant).map_err(invalid)?,
    };
    if keys.driver == keys.ecu || keys.ecu == keys.plant || keys.driver == keys.plant {
        return Err(invalid("a key per sender: two of them are the same".into()));
    }
    Ok(keys)
}

/// Three new keys from the operating system's random source.
pub fn generate() -> std::io::Result<RigKeys> {
    let mut bytes = [0u8; 48];
    std::fs::File::open("/dev/urandom")?.read_exact(&mut bytes)?;
    let part = |k: usize| -> Key {
        let mut key = [0u8; 16];
        key.copy_from_slice(&bytes[16 * k..16 * k + 16]);
        key
    };
    Ok(RigKeys { driver: part(0), ecu: part(1), plant: part(2) })
}

/// Writes a new key file (refused if one is there), readable by its owner
/// only.
pub fn write_new(path: &Path, keys: &RigKeys) -> Result<(), KeyFileError> {
    use std::os::unix::fs::OpenOptionsExt;
    let io = |source| KeyFileError::Io { path: path.to_path_buf(), source };
    let hex = |k: &Key| k.iter().map(|b| format!("{b:02x}")).collect::<String>();
    let mut f = std::fs::OpenOptions::new().write(true).create_new(true).mode(0o600).open(path).map_err(io)?;
    write!(
        f,
        "# hev keys new: SecOC keys of one rig (AES-128, hex), a key per sender. Keep it secret.\n\
         driver = \"{}\"\necu = \"{}\"\nplant = \"{}\"\n",
        hex(&keys.driver),
        hex(&keys.ecu),
        hex(&keys.plant)
    )
    .map_err(io)?;
    f.sync_all().map_err(io)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_file_reads_back_and_is_its_owners_only() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("hev-keys-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("keys.toml");
        let _ = std::fs::remove_file(&p);
        let k = generate().unwrap();
        write_new(&p, &k).unwrap();
        assert_eq!(load(&p).unwrap(), k);
        assert_eq!(std::fs::metadata(&p).unwrap().permissions().mode() & 0o777, 0o600);
        assert!(matches!(write_new(&p, &k), Err(KeyFileError::Io { .. })), "not over an existing file");
        // bad files name what is wrong, never a key
        for (text, says) in [
            ("driver = \"00\"\necu = \"00\"\nplant = \"00\"\n", "driver: a key is 32 hex digits"),
            ("driver = \"zz112233445566778899aabbccddeeff\"\n", "not a key file"),
            (
                &format!("driver = \"{0}\"\necu = \"{0}\"\nplant = \"{0}\"\n", "ab".repeat(16)),
                "two of them are the same",
            ),
            (
                &format!(
                    "driver = \"{}\"\necu = \"{}\"\nplant = \"{}x\"\n",
                    "ab".repeat(16),
                    "cd".repeat(16),
                    "ef".repeat(16)
                ),
                "plant: a key is 32 hex digits",
            ),
        ] {
            std::fs::write(&p, text).unwrap();
            let e = load(&p).unwrap_err().to_string();
            assert!(e.contains(says), "{e}");
            assert!(!e.contains("abab") && !e.contains("cdcd"), "a key in the message: {e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
