use nalgebra::{Matrix5, Vector3};
use proptest::prelude::*;

use super::*;
use crate::arm5::ArmGeometry;

/// The weld robot's arm (`scenes/parts/weld_robot.ron`).
fn links() -> ArmLinks {
    let (z, y) = (Vector3::z(), Vector3::y());
    let masses = [3.0, 2.5, 4.0, 1.0, 0.5];
    ArmLinks {
        axes: [z, y, y, y, z],
        lengths: [0.10, 0.23, 0.27, 0.10, 0.05],
        masses,
        inertias: masses.map(|m| m * 1.0e-4),
    }
}

fn joints() -> impl Strategy<Value = Joints5> {
    proptest::array::uniform5(-3.0..3.0f64).prop_map(Joints5::from)
}

fn kinetic_energy(l: &ArmLinks, q: &Joints5, dq: &Joints5) -> f64 {
    // From the links' own motion by central differences of their frames.
    let h = 1.0e-6;
    let (before, after) = (l.frames(&(q - dq * h)), l.frames(&(q + dq * h)));
    let mut t = 0.0;
    for i in 0..5 {
        let v = (l.centre_of_mass(&after, i) - l.centre_of_mass(&before, i)) / (2.0 * h);
        let turn = after.rotations[i] * before.rotations[i].inverse();
        let w = turn.scaled_axis() / (2.0 * h);
        t += 0.5 * l.masses[i] * v.norm_squared() + 0.5 * l.inertias[i] * w.norm_squared();
    }
    t
}

#[test]
fn the_tip_is_the_kinematics_tip() {
    let l = links();
    let geometry = ArmGeometry {
        base_height: 0.10,
        a2: 0.23,
        a3: 0.27,
        tool: 0.15,
        limits: [(-4.0, 4.0); 5],
    };
    for q in [
        Joints5::zeros(),
        Joints5::new(0.0, 1.5819, 2.1486, -0.5889, 0.0),
        Joints5::new(0.3, -0.4, 1.1, 0.7, -2.0),
    ] {
        let (tip, rotation) = l.tip(&q);
        assert!((tip - geometry.tip(&q)).norm() < 1e-12, "{tip} at {q}");
        assert!((rotation.matrix() - geometry.torch_rotation(&q).matrix()).norm() < 1e-12);
    }
}

proptest! {
    #[test]
    fn the_mass_matrix_gives_the_links_kinetic_energy(q in joints(), dq in proptest::array::uniform5(-2.0..2.0f64)) {
        let l = links();
        let dq = Joints5::from(dq);
        let m = l.mass_matrix(&l.frames(&q));
        let t = 0.5 * dq.dot(&(m * dq));
        let expected = kinetic_energy(&l, &q, &dq);
        prop_assert!((t - expected).abs() <= 1e-6 * (1.0 + expected), "{t} against {expected}");
    }

    #[test]
    fn the_mass_matrix_is_symmetric_positive_definite(q in joints()) {
        let l = links();
        let m: Matrix5<f64> = l.mass_matrix(&l.frames(&q));
        prop_assert!((m - m.transpose()).norm() == 0.0);
        prop_assert!(m.cholesky().is_some());
    }

    #[test]
    fn holding_still_takes_the_potential_energys_gradient(q in joints()) {
        // τ = ∂V/∂q with V = −Σ m g·c: what the joints must carry against gravity.
        let l = links();
        let base = BaseMotion { gravity: Vector3::new(0.3, -9.81, 1.2), ..BaseMotion::default() };
        let v = |q: &Joints5| {
            let f = l.frames(q);
            (0..5).map(|i| -l.masses[i] * base.gravity.dot(&l.centre_of_mass(&f, i))).sum::<f64>()
        };
        let tau = l.inverse_dynamics(&q, &Joints5::zeros(), &Joints5::zeros(), &base).torques;
        for i in 0..5 {
            let mut e = Joints5::zeros();
            e[i] = 1.0e-6;
            let gradient = (v(&(q + e)) - v(&(q - e))) / 2.0e-6;
            prop_assert!((tau[i] - gradient).abs() < 1e-6, "joint {}: {} against {}", i + 1, tau[i], gradient);
        }
    }

    #[test]
    fn a_locked_arm_loads_its_base_as_one_rigid_body(
        q in joints(),
        acc in proptest::array::uniform3(-5.0..5.0f64),
        w in proptest::array::uniform3(-2.0..2.0f64),
        alpha in proptest::array::uniform3(-5.0..5.0f64),
    ) {
        // Joints still: the base pushes the arm's mass as one body, m (a_c − g), and turns it,
        // I α + ω × I ω + c × m a_c about the base's origin.
        let l = links();
        let base = BaseMotion {
            angular_velocity: Vector3::from(w),
            angular_acceleration: Vector3::from(alpha),
            acceleration: Vector3::from(acc),
            gravity: Vector3::new(0.0, -9.81, 0.0),
        };
        let frames = l.frames(&q);
        let (mass, com, inertia) = l.locked_inertia(&frames);
        let (wb, ab) = (base.angular_velocity, base.angular_acceleration);
        let a_c = base.acceleration - base.gravity + ab.cross(&com) + wb.cross(&wb.cross(&com));
        let f = l.inverse_dynamics_at(&frames, &Joints5::zeros(), &Joints5::zeros(), &base);
        prop_assert!((f.base_force - a_c * mass).norm() < 1e-9);
        let torque = inertia * ab + wb.cross(&(inertia * wb)) + com.cross(&(a_c * mass));
        prop_assert!((f.base_torque - torque).norm() < 1e-9, "{} against {}", f.base_torque, torque);
    }
}

#[test]
fn a_free_arm_keeps_its_energy() {
    // No gravity, a fixed base, no torque: M q̈ = −h(q, q̇), RK4 at 0.1 ms for 1 s.
    let l = links();
    let still = BaseMotion::default();
    let accel = |q: &Joints5, dq: &Joints5| {
        let f = l.frames(q);
        let h = l.inverse_dynamics_at(&f, dq, &Joints5::zeros(), &still).torques;
        l.mass_matrix(&f).cholesky().expect("positive definite").solve(&(-h))
    };
    let (mut q, mut dq) = (
        Joints5::new(0.2, 1.0, 1.5, -0.5, 0.0),
        Joints5::new(1.0, -0.5, 0.8, 1.5, 3.0),
    );
    let energy = |q: &Joints5, dq: &Joints5| 0.5 * dq.dot(&(l.mass_matrix(&l.frames(q)) * dq));
    let start = energy(&q, &dq);
    let h = 1.0e-4;
    for _ in 0..10_000 {
        let (k1q, k1v) = (dq, accel(&q, &dq));
        let (k2q, k2v) = (
            dq + k1v * (h / 2.0),
            accel(&(q + k1q * (h / 2.0)), &(dq + k1v * (h / 2.0))),
        );
        let (k3q, k3v) = (
            dq + k2v * (h / 2.0),
            accel(&(q + k2q * (h / 2.0)), &(dq + k2v * (h / 2.0))),
        );
        let (k4q, k4v) = (dq + k3v * h, accel(&(q + k3q * h), &(dq + k3v * h)));
        q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
        dq += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
    }
    let end = energy(&q, &dq);
    assert!((end - start).abs() < 1e-8 * start, "{start} → {end}");
}
