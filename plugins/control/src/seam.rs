//! The seam detector: finds the groove in each frame the seam camera delivers (a sensor
//! plugin, so a user's own detector can take its place: it reads `CameraImage` and writes
//! `SeamMeasurement`, nothing else).

use ferroclimb_core::{
    EstimateStage, Tick,
    ecs::*,
    weld::{CameraImage, SeamCamera, SeamDetection, SeamMeasurement},
};
use ferroclimb_vision::{DetectScratch, Detection, detect};

/// Detects the seam in every fresh frame with `ferroclimb_vision::detect`.
#[derive(Clone, Copy, Debug, Default)]
pub struct SeamDetectorPlugin {
    /// Contrast and depth thresholds.
    pub settings: Detection,
}

#[derive(Resource, Clone, Copy)]
struct Settings(Detection);

impl Plugin for SeamDetectorPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(Settings(self.settings))
            .add_systems(Tick, detect_seams.in_set(EstimateStage::Sensors));
    }
}

fn detect_seams(
    settings: Res<Settings>,
    mut cameras: Query<(&SeamCamera, &CameraImage, &mut SeamMeasurement)>,
    mut scratch: Local<DetectScratch>,
) {
    for (camera, image, mut measurement) in &mut cameras {
        measurement.0 = image.fresh.then(|| SeamDetection {
            seq: image.seq,
            exposed: image.exposed,
            reading: detect(&camera.optics, &settings.0, &image.pixels, &mut scratch),
        });
    }
}
