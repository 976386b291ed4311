//! The control tick allocates nothing: a counting allocator around the CNN and arm SMC tick,
//! the platform tick, and the crossing machine with its adhesion margins.

use std::{
    alloc::{GlobalAlloc, Layout, System},
    cell::Cell,
};

use ferroclimb_control::{
    arm_smc::{self, ArmGains},
    cnn::{CnnCompensator, CnnLearning, CnnShape, CnnWeights, LearnedLayers, UpdateScale},
};
use ferroclimb_model::arm::{JointSinusoid, Joints2, TwoLinkArm};

struct Counting;

// Per thread: libtest's own thread allocates for its bookkeeping while the test thread runs (a
// global counter once saw 4 of those in CI); only the tick's own thread is measured.
thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // `try_with`: the slot may be gone while a thread is being torn down.
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn control_ticks_do_not_allocate() {
    arm_tick_with_its_cnn();
    platform_tick();
    crossing_tick_with_its_adhesion_margin();
}

fn crossing_tick_with_its_adhesion_margin() {
    use ferroclimb_control::crossing::{CrossingConfig, CrossingInput, CrossingMachine};
    use ferroclimb_model::adhesion::{AdhesionLoad, SupportPoint, margin, weight_in_body};
    use nalgebra::{Vector2, Vector3};
    let mut m = CrossingMachine::new(CrossingConfig {
        axle_x: [0.3, 0.0, -0.3],
        wheel_radius: 0.05,
        lidar_x: 0.39,
        trigger_range: 0.3,
        obstacle_depth: 0.09,
        clearance: 0.03,
        lift_height: 0.095,
        extension_tolerance: 0.004,
        confirm_ticks: 5,
        confirm_timeout: 100,
        min_margin: 1.5,
        creep_speed: 0.03,
    });
    let points: Vec<SupportPoint> = [0.3, 0.0, -0.3]
        .iter()
        .flat_map(|&x| {
            [0.2, -0.2].map(|y| SupportPoint {
                at: Vector2::new(x, y),
                pull: 781.25,
            })
        })
        .collect();
    let before = allocations();
    for k in 0..1000 {
        let load = AdhesionLoad {
            weight: weight_in_body(Vector3::new(0.0, -1.0, 0.0), Vector3::z(), 1.57, 984.8),
            centroid: Vector3::new(0.025, 0.0, 0.28),
        };
        let lift = [
            margin(&points[2..], &load, 0.6).min(),
            margin(&points[..4], &load, 0.6).min(),
            margin(&points[..4], &load, 0.6).min(),
        ];
        let out = m.step(&CrossingInput {
            lidar: Some(2.0 - k as f64 * 1e-3),
            travelled: k as f64 * 3e-5,
            extension: [0.0; 3],
            attached: [true; 3],
            lift_margin: lift,
            fault: false,
            reset: false,
        });
        std::hint::black_box(out);
    }
    assert_eq!(allocations(), before, "the crossing tick allocated");
}

fn arm_tick_with_its_cnn() {
    let shape = CnnShape::PAPER;
    let learning = CnnLearning {
        rate_weights: 5.0,
        rate_biases: 5.0,
        scale: UpdateScale::PerTime,
        layers: LearnedLayers::All,
        batch_norm: Some(1e-5),
        output_limit: 1e4,
    };
    let mut cnn = CnnCompensator::new(shape, learning, CnnWeights::uniform(&shape, 0)).unwrap();
    let plant = TwoLinkArm {
        m2: 2.5,
        m3: 4.0,
        a2: 0.23,
        a3: 0.27,
        g: 9.8,
    };
    let gains = ArmGains {
        lambda: Joints2::new(10.0, 10.0),
        beta: 100.0,
        eta: 1.0,
        nominal: plant.with_mass_scale(0.8),
        torque_limit: 1e3,
    };
    let reference = JointSinusoid::paper();
    let before = allocations();
    for k in 0..1000 {
        let t = k as f64 * 1e-3;
        let q = Joints2::new(t.cos() + 0.01, t.sin() - 0.01);
        let out = arm_smc::step(&gains, &q, &Joints2::zeros(), &reference.at(t), Some(&mut cnn), 1e-3).unwrap();
        std::hint::black_box(out);
    }
    assert_eq!(allocations() - before, 0, "allocations in 1000 ticks");
}

fn platform_tick() {
    use ferroclimb_control::{AdaptiveLaw, NewReachingLaw, PlatformGains, ReachingLaw, platform_smc};
    use ferroclimb_model::{ConstantTwistPath, Pose, ReferenceTrajectory, Twist, platform::kinematics_rk4_step};
    let gains = PlatformGains {
        law_v: ReachingLaw::New(NewReachingLaw::new(1.0, 0.89, 1.5, 1.7, 0.5, 0.5)),
        law_omega: ReachingLaw::New(NewReachingLaw::new(1.1, 0.89, 0.9, 1.6, 0.5, 0.5)),
        gamma: 0.1,
        adaptive: AdaptiveLaw::Derived,
        min_denominator: 1e-3,
        d_hat_range: [f64::NEG_INFINITY, f64::INFINITY],
        lateral_gain: 1.0,
    };
    let r = ReferenceTrajectory::Consistent(ConstantTwistPath::new(
        Pose::new(1.0, 0.0, 0.0),
        Twist::new(1.5, 1.0),
        0.025,
    ));
    let (mut pose, mut d_hat) = (Pose::new(1.0, 1.0, 1.0), 0.06);
    let before = allocations();
    for k in 0..1000 {
        let out = platform_smc::step(&gains, &pose, &r.at(k as f64 * 1e-3), d_hat, 1e-3).unwrap();
        d_hat = out.d_hat;
        pose = kinematics_rk4_step(&pose, out.twist, 0.025, 1e-3);
    }
    assert_eq!(allocations() - before, 0, "allocations in 1000 ticks");
}
