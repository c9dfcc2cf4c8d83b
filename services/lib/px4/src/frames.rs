//! The one place where PX4's frames become rollo's (MODEL.md's) frames.
//!
//! - **Body.** PX4's is FRD (x forward, y right, z down). rollo's body
//!   frame of the shell is FLU (x forward, y left, z up: the rotors' plane
//!   is its xy-plane, their axes near +z). Mount the flight controller so
//!   that its FRD frame (after `SENS_BOARD_ROT`) is the shell's x forward.
//!   FRD → FLU is a half turn about x: (x, y, z) ↦ (x, −y, −z).
//! - **World.** PX4's is NED (north, east, down). rollo's inertial frame
//!   has z up; it is taken as ENU (x east, y north, z up, REP 103):
//!   (n, e, d) ↦ (e, n, −d).
//! - **Attitude.** PX4's q rotates FRD body to NED; rollo's rotates FLU
//!   body to ENU: q_rollo = q_ENU←NED ⊗ q_px4 ⊗ q_FRD←FLU.

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// A vector in PX4's FRD body frame, in rollo's FLU body frame.
pub fn frd_to_flu(v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, -v.y, -v.z)
}

/// A vector in rollo's FLU body frame, in PX4's FRD body frame (its own inverse).
pub fn flu_to_frd(v: Vector3<f64>) -> Vector3<f64> {
    frd_to_flu(v)
}

/// A vector in PX4's NED world frame, in rollo's ENU inertial frame.
pub fn ned_to_enu(v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// A vector in rollo's ENU inertial frame, in PX4's NED world frame (its own inverse).
pub fn enu_to_ned(v: Vector3<f64>) -> Vector3<f64> {
    ned_to_enu(v)
}

/// The rotation taking NED coordinates to ENU ones.
fn enu_from_ned() -> UnitQuaternion<f64> {
    // (n, e, d) ↦ (e, n, −d): a half turn about the axis (1, 1, 0)/√2.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, s, s, 0.0))
}

/// The rotation taking FLU coordinates to FRD ones: a half turn about x.
fn frd_from_flu() -> UnitQuaternion<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(0.0, 1.0, 0.0, 0.0))
}

/// PX4's attitude (FRD body → NED), as rollo's (FLU body → ENU).
pub fn attitude_to_rollo(q_ned_frd: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    enu_from_ned() * q_ned_frd * frd_from_flu()
}

/// rollo's attitude (FLU body → ENU), as PX4's (FRD body → NED).
pub fn attitude_to_px4(q_enu_flu: UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    enu_from_ned().inverse() * q_enu_flu * frd_from_flu().inverse()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vector3<f64>, b: Vector3<f64>) {
        assert!((a - b).norm() < 1e-12, "{a} vs {b}");
    }

    #[test]
    fn a_known_rotation_reads_the_same_through_both_frames() {
        // PX4: the vehicle yawed 90° (nose east) and pitched 30° nose up.
        let yaw = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
        let pitch = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians());
        let q_px4 = yaw * pitch;
        // Its nose (FRD +x) points east and 30° up: NED (0, cos30, −sin30).
        let nose_ned = q_px4 * Vector3::x();
        close(nose_ned, Vector3::new(0.0, 30f64.to_radians().cos(), -0.5));
        let q = attitude_to_rollo(q_px4);
        // In rollo's frames the same nose (FLU +x) is ENU (cos30, 0, sin30).
        close(
            q * Vector3::x(),
            Vector3::new(30f64.to_radians().cos(), 0.0, 0.5),
        );
        close(q * Vector3::x(), ned_to_enu(nose_ned));
        // Any body vector maps consistently through both frames.
        let v_flu = Vector3::new(0.3, -1.2, 2.0);
        close(q * v_flu, ned_to_enu(q_px4 * flu_to_frd(v_flu)));
        // And back.
        let back = attitude_to_px4(q);
        assert!(back.angle_to(&q_px4) < 1e-12);
    }

    #[test]
    fn level_and_north_is_identity_up_to_the_axis_swaps() {
        let q = attitude_to_rollo(UnitQuaternion::identity());
        // Nose north: ENU +y; FLU up is ENU up.
        close(q * Vector3::x(), Vector3::y());
        close(q * Vector3::z(), Vector3::z());
        // Gravity's reaction at rest: PX4 reads −g on FRD z; rollo +g on FLU z.
        close(
            frd_to_flu(Vector3::new(0.0, 0.0, -9.81)),
            Vector3::new(0.0, 0.0, 9.81),
        );
    }
}
