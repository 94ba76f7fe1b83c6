//! The longer plant steps against the 1 ms reference (#33): each of
//! `VALIDATED_STEPS_MS` holds `TOLERANCES` on UDDS and HWFET (fuel, end SOC,
//! EPA tracking; UDDS also from 35 % and 75 % SOC, where the battery works),
//! the paper's three runs and Fig. 8's variant (settled speeds, final speed,
//! Table 2 raw and corrected) and the audit. The deviations are printed
//! (`--nocapture`) for docs/speed.md. One test per step, so that they run
//! side by side; the reference is run once, by whichever comes first.
use std::sync::OnceLock;

use hev_plant::VehicleParams;
use hev_sim::step::{self, Figures, VALIDATED_STEPS_MS};

fn figures_at(ms: u64) -> Figures {
    let p = step::with_step_ms(&VehicleParams::paper(), ms).expect("validated");
    Figures::of(&p).expect("runs")
}

fn reference() -> &'static Figures {
    static REFERENCE: OnceLock<Figures> = OnceLock::new();
    REFERENCE.get_or_init(|| figures_at(step::REFERENCE_STEP_MS))
}

fn holds_the_references_answers(ms: u64) {
    assert!(VALIDATED_STEPS_MS.contains(&ms));
    let reference = reference();
    assert!(reference.audit_failures.is_empty(), "the reference fails the audit: {:?}", reference.audit_failures);
    assert!(
        reference.cycles.iter().all(|c| c.3 == 0),
        "the reference leaves the EPA's tolerance: {:?}",
        reference.cycles
    );
    let figures = figures_at(ms);
    let d = figures.against(reference);
    println!("{}", step::to_table(ms, &d));
    println!("{}", step::to_table(ms, &figures.shown_against(reference)));
    // every figure is there: 6 cycle runs x 3, 4 runs x (4 speeds + Table 2's 4 where they apply)
    assert_eq!(d.len(), 6 * 3 + 4 * 4 + 2 * 4, "{ms} ms: {} figures", d.len());
    let failed: Vec<String> = d.iter().filter(|x| !x.holds()).map(|x| format!("{x:?}")).collect();
    assert!(failed.is_empty(), "{ms} ms: figures outside their tolerance:\n{}", failed.join("\n"));
}

#[test]
fn a_2_ms_step_gives_the_references_answers() {
    holds_the_references_answers(2);
}

#[test]
fn a_5_ms_step_gives_the_references_answers() {
    holds_the_references_answers(5);
}

#[test]
fn a_10_ms_step_gives_the_references_answers() {
    holds_the_references_answers(10);
}
