//! The one place that converts rpm and rad/s.

/// rad/s in one rpm.
pub const RAD_S_PER_RPM: f64 = core::f64::consts::PI / 30.0;

/// rpm in one rad/s (a product is cheaper than a quotient on a step's
/// critical path; the two differ by rounding).
pub const RPM_PER_RAD_S: f64 = 30.0 / core::f64::consts::PI;

/// rpm → rad/s.
pub fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * RAD_S_PER_RPM
}

/// rad/s → rpm.
pub fn rad_s_to_rpm(rad_s: f64) -> f64 {
    rad_s * RPM_PER_RAD_S
}
