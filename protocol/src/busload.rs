//! Bus load from the DBC: worst-case bit stuffing and the cycle times, at
//! a bit rate the caller names (docs/commands.md's figures: 500 kbit/s and
//! 1 Mbit/s).
use crate::MESSAGES;

/// Bits on the wire of a classic data frame with an 11-bit ID and `n`
/// data bytes, with the worst-case number of stuff bits:
/// 47 + 8n fixed bits, of which 34 + 8n are stuffable, one stuff bit per 4.
pub fn frame_bits_worst_case(n: usize) -> u32 {
    let n = n as u32;
    47 + 8 * n + (34 + 8 * n - 1) / 4
}

/// One line of the report.
#[derive(Clone, Debug)]
pub struct Row {
    /// Message name.
    pub name: &'static str,
    /// Its ID.
    pub id: u16,
    /// Cycle time.
    pub cycle_ms: u16,
    /// Bits per frame, worst case.
    pub bits: u32,
    /// Bits per second.
    pub bits_per_s: f64,
}

/// Every message with a cycle time.
pub fn rows() -> impl Iterator<Item = Row> {
    MESSAGES.iter().filter(|m| m.cycle_time_ms > 0).map(|m| {
        let bits = frame_bits_worst_case(m.dlc);
        Row {
            name: m.name,
            id: m.id,
            cycle_ms: m.cycle_time_ms,
            bits,
            bits_per_s: bits as f64 * 1000.0 / m.cycle_time_ms as f64,
        }
    })
}

/// Load as a fraction of the bit rate.
pub fn load(bit_rate: f64) -> f64 {
    rows().map(|r| r.bits_per_s).sum::<f64>() / bit_rate
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eight_byte_frame_worst_case_is_135_bits() {
        assert_eq!(frame_bits_worst_case(8), 135);
        assert_eq!(frame_bits_worst_case(0), 55);
    }

    /// The schedule's worst case (every frame with its most stuff bits)
    /// under 45 % of 500 kbit/s: SecOC's cryptographic PDUs (#31) took it
    /// from 31.1 % to 40.5 %; half the bus is the usual design ceiling, and
    /// this leaves room for the diagnostic and XCP traffic beside it.
    #[test]
    fn schedule_stays_under_45_percent_at_500k() {
        let l = load(500_000.0);
        assert!(l < 0.45, "{l}");
        assert!(l > 0.40, "the cryptographic PDUs counted: {l}");
        assert!(l > 0.1, "every cyclic frame counted: {l}");
    }
}
