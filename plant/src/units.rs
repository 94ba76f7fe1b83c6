//! The one place that converts rpm and rad/s.

/// rad/s in one rpm.
pub const RAD_S_PER_RPM: f64 = core::f64::consts::PI / 30.0;

/// rpm → rad/s.
pub fn rpm_to_rad_s(rpm: f64) -> f64 {
    rpm * RAD_S_PER_RPM
}

/// rad/s → rpm.
pub fn rad_s_to_rpm(rad_s: f64) -> f64 {
    rad_s / RAD_S_PER_RPM
}
