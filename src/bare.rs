//! The same platform run as `Simulation`, as a plain loop over the pure functions: the
//! baseline that the ECS's overhead is measured against, and a check that the ECS adds
//! nothing to the numbers.

use ferroclimb_control::{PlatformGains, platform_smc};
use ferroclimb_core::{PlatformSample, platform::TelemetrySample};
use ferroclimb_model::{DiffDrive, Pose, ReferenceTrajectory, platform::kinematics_rk4_step};

/// The state of a bare platform run.
#[derive(Clone, Debug)]
pub struct BarePlatform {
    /// Controller gains.
    pub gains: PlatformGains,
    /// Reference.
    pub reference: ReferenceTrajectory,
    /// Drive geometry.
    pub drive: DiffDrive,
    /// True pose.
    pub pose: Pose,
    /// True centroid offset d.
    pub d: f64,
    /// d̂.
    pub d_hat: f64,
    /// dt.
    pub dt: f64,
    /// Tick index.
    pub tick: u64,
}

impl BarePlatform {
    /// One tick: measure, control, convert to wheel speeds and back, integrate. Returns the
    /// recorded sample, or `None` if the controller faulted.
    #[inline]
    pub fn tick(&mut self) -> Option<PlatformSample> {
        let t = self.tick as f64 * self.dt;
        let r = self.reference.at(t);
        let out = platform_smc::step(&self.gains, &self.pose, &r, self.d_hat, self.dt).ok()?;
        let (left, right) = self.drive.wheel_speeds(out.twist);
        let u = self.drive.twist(left, right);
        let sample = PlatformSample::new(
            t,
            self.pose,
            &TelemetrySample {
                step: out,
                d_hat_used: self.d_hat,
                reference: r,
            },
        );
        self.d_hat = out.d_hat;
        let d = self.d;
        self.pose = kinematics_rk4_step(&self.pose, u, d, self.dt);
        self.tick += 1;
        Some(sample)
    }
}

/// A bare run of the scene's `index`-th controller (a platform controller), with the scene's
/// model backend; `None` if that controller is not a platform controller.
pub fn from_scene(scene: &ferroclimb_scene::Scene, index: usize) -> Option<BarePlatform> {
    use ferroclimb_scene::{
        schema::{ModelBackend, PlatformController},
        spawn,
    };
    let spec = scene.controllers.get(index)?.get::<PlatformController>()?;
    // The bare loop is the kinematic model; a physics backend has no bare twin.
    scene.backend.get::<ModelBackend>()?;
    let driven = scene.robot.wheel_pairs.iter().find_map(|p| match p {
        ferroclimb_scene::schema::Part::Inline(w) if w.driven => Some(w),
        _ => None,
    })?;
    Some(BarePlatform {
        gains: spawn::platform_gains(scene, spec),
        reference: spawn::reference(&spec.reference),
        drive: DiffDrive {
            wheel_radius: driven.radius.get(),
            half_track: driven.track.get() / 2.0,
        },
        pose: spawn::pose(&scene.robot.initial_pose),
        d: scene.robot.body.centroid_offset.get(),
        d_hat: spec.d_hat0.get(),
        dt: scene.run.dt.get(),
        tick: 0,
    })
}

/// A bare run of the arm's joints 2 and 3: plant, controller and compensator as a plain loop.
#[derive(Clone, Debug)]
pub struct BareArm {
    /// The true arm.
    pub plant: ferroclimb_model::arm::TwoLinkArm,
    /// Controller gains (with the nominal model).
    pub gains: ferroclimb_control::arm_smc::ArmGains,
    /// The reference.
    pub reference: ferroclimb_model::arm::JointSinusoid,
    /// The CNN, if the controller has one.
    pub compensator: Option<ferroclimb_control::cnn::CnnCompensator>,
    /// Disturbance d(t) = amplitude · sin(ω t).
    pub disturbance: (ferroclimb_model::arm::Joints2, f64),
    /// State (q2, q3, q̇2, q̇3).
    pub state: nalgebra::Vector4<f64>,
    /// dt.
    pub dt: f64,
    /// Tick index.
    pub tick: u64,
}

impl BareArm {
    /// One tick: measure, control (eq. 27, CNN forward and update), integrate with RK4 and
    /// the disturbance evaluated inside the step. `None` when the controller faults.
    pub fn tick(&mut self) -> Option<ferroclimb_core::ArmSample> {
        use ferroclimb_model::arm::Joints2;
        let t = self.tick as f64 * self.dt;
        let (q, dq) = (
            Joints2::new(self.state[0], self.state[1]),
            Joints2::new(self.state[2], self.state[3]),
        );
        let r = self.reference.at(t);
        let out =
            ferroclimb_control::arm_smc::step(&self.gains, &q, &dq, &r, self.compensator.as_mut(), self.dt).ok()?;
        let sample = ferroclimb_core::ArmSample::new(t, q.into(), dq.into(), &r, &out);
        self.state =
            ferroclimb_model::arm::integrate(&self.plant, &self.state, &out.tau, self.disturbance, t, self.dt)?;
        self.tick += 1;
        Some(sample)
    }
}

/// A bare run of a planned arm run of the scene; `None` if it is not an arm controller.
pub fn arm_from_scene(scene: &ferroclimb_scene::Scene, plan: &crate::RunPlan) -> Option<BareArm> {
    use ferroclimb_scene::{
        schema::{ArmController, Compensator, Disturbance, ModelBackend},
        spawn,
    };
    let spec = plan.controller.get::<ArmController>()?;
    let joints = &scene.robot.arm.joints;
    let (q2, q3) = (joints.get(1)?.initial.get(), joints.get(2)?.initial.get());
    // The bare arm is the model backend's plant; another backend has no bare twin.
    let disturbance = match &scene.backend.get::<ModelBackend>()?.arm_disturbance {
        Disturbance::None => (ferroclimb_model::arm::Joints2::zeros(), 0.0),
        Disturbance::Sine { amplitude, omega } => (
            ferroclimb_model::arm::Joints2::new(amplitude.0.get(), amplitude.1.get()),
            omega.get(),
        ),
    };
    Some(BareArm {
        plant: spawn::arm_plant(scene)?,
        gains: spawn::arm_gains(scene, spec, plan.mass_scale)?,
        reference: spawn::joint_reference(&spec.reference),
        compensator: match &spec.compensator {
            Compensator::None => None,
            Compensator::Cnn(c) => Some(spawn::cnn(c).ok()?),
        },
        disturbance,
        state: nalgebra::Vector4::new(q2, q3, 0.0, 0.0),
        dt: scene.run.dt.get(),
        tick: 0,
    })
}
