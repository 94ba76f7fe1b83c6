//! Stamps `hev --version` with the git commit and the DBC's SHA-256, so a
//! trace or a report can be tied to the frames and code that made it.
use std::process::Command;

use sha2::{Digest, Sha256};

const DBC_PATH: &str = "../dbc/hev.dbc";

fn main() {
    println!("cargo:rerun-if-changed={DBC_PATH}");
    println!("cargo:rerun-if-changed=../.git/HEAD");
    println!("cargo:rerun-if-changed=../.git/refs/heads");
    let dbc = std::fs::read(DBC_PATH).unwrap_or_default();
    let hash: String = Sha256::digest(&dbc).iter().take(8).map(|b| format!("{b:02x}")).collect();
    let commit = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into());
    let dirty = Command::new("git")
        .args(["status", "--porcelain", "--untracked-files=no"])
        .output()
        .ok()
        .is_some_and(|o| o.status.success() && !o.stdout.is_empty());
    println!("cargo:rustc-env=HEV_GIT_COMMIT={commit}{}", if dirty { "-dirty" } else { "" });
    println!("cargo:rustc-env=HEV_DBC_SHA256={hash}");
}
