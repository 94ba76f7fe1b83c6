//! A random-MAC flood against a SecOC receiver (#31's figure, run by hand:
//! `cargo run --release -p hev-protocol --example secoc_flood [FRAMES]`):
//! FRAMES forged secured PDUs, each a random payload, freshness byte and
//! MAC, at a receiver that tries three rebuilds a frame (`sync_attempts` 2),
//! on both cores. Of the four reset flags a forgery may carry, one names no
//! cycle the receiver takes (refused without a CMAC), one the last cycle
//! (a match there is older than the last value: refused as a replay), two
//! this cycle or the next: three 24-bit MACs each. So the expected
//! acceptance is 2/4 × 3 × 2^-24 = 8.9e-8 a frame, and 2.25 CMACs are
//! computed a frame on average. Prints how many it accepted against that,
//! and the time per verification and per CMAC.
use std::time::Instant;

use hev_protocol::secoc::{SecOcReceiver, SecOcSender};

/// SplitMix64: a fixed generator, the same flood on every machine.
fn next(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn flood(seed: u64, frames: u64) -> (u64, u64) {
    let key = [0x5A; 16];
    let sync = Some((7, 3));
    let mut rx = SecOcReceiver::new(0x0200, 2);
    // one genuine frame first: the receiver has a last value, as on a bus
    let genuine = SecOcSender::new(0x0200).secure(&key, 7, 3, &[0; 8]).expect("secures");
    rx.verify(&key, sync, genuine.as_bytes()).expect("the genuine frame");
    let start = rx;
    let (mut state, mut accepted) = (seed, 0);
    let mut pdu = [0u8; 12];
    for _ in 0..frames {
        let (a, b) = (next(&mut state), next(&mut state));
        pdu[..8].copy_from_slice(&a.to_le_bytes());
        pdu[8..].copy_from_slice(&b.to_le_bytes()[..4]);
        if rx.verify(&key, sync, &pdu).is_ok() {
            accepted += 1;
            // back to the state after the genuine frame, so that every
            // forgery meets the same receiver and the rate is the per-frame
            // one (on a bus an accepted forgery in the next cycle would move
            // it there, and halve the rate after it)
            rx = start;
        }
    }
    (accepted, frames)
}

fn main() {
    let frames: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(1 << 26);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()) as u64;
    let t = Instant::now();
    let handles: Vec<_> =
        (0..threads).map(|i| std::thread::spawn(move || flood(0x5EC0C + i, frames / threads))).collect();
    let (mut accepted, mut total) = (0, 0);
    for h in handles {
        let (a, n) = h.join().expect("a flood thread");
        accepted += a;
        total += n;
    }
    let wall = t.elapsed().as_secs_f64();
    let rate = 1.5 / f64::from(1u32 << 24);
    println!(
        "frames {total} accepted {accepted} expected {:.2} rate {:.3e} expected_rate {rate:.3e}",
        total as f64 * rate,
        accepted as f64 / total as f64
    );
    println!(
        "wall_s {wall:.1} threads {threads} us_per_verify {:.3} us_per_cmac {:.3}",
        wall * threads as f64 / total as f64 * 1e6,
        wall * threads as f64 / (2.25 * total as f64) * 1e6
    );
}
