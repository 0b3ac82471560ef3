//! The viewer's layout and its camera: the 3-D world beside one plot per scalar, the world
//! seen from where the episode can be read (from above on a planar problem, obliquely from
//! the front on an arm), framing the plant and its first step's rollouts.
//!
//! The SDK's blueprint builder has no camera setting; the camera (`EyeControls3D`, a property
//! of the 3-D view) is logged into the same blueprint store as the layout before the
//! blueprint is activated.

use super::entity;
use crate::error::{Error, Result};
use rerun::RecordingStreamBuilder;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, BlueprintPanel, ContainerLike, Horizontal, SelectionPanel,
    Spatial3DView, TimePanel, TimeSeriesView, Vertical,
};
use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg};
use rerun::external::re_sdk_types::blueprint::archetypes::EyeControls3D;
use rerun::external::re_sdk_types::blueprint::components::{PanelState, PlayState};

/// Vertical field of view of Rerun's 3-D camera (its default), radians.
const FOV_Y: f64 = 55.0 * std::f64::consts::PI / 180.0;

/// Where the camera is and what it looks at, in world coordinates (z up).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eye {
    /// Camera position.
    pub position: [f64; 3],
    /// The point looked at (and orbited around).
    pub target: [f64; 3],
    /// The camera's up direction.
    pub up: [f64; 3],
}

impl Eye {
    /// A camera that frames the box `min..max`: from above when the box is flat in z (a
    /// planar problem; x to the right, y up the picture), otherwise from the front, right
    /// and above (an arm seen from where it reaches, a little from the side).
    ///
    /// `facing` is the horizontal direction the action goes (an arm's rollouts from its base):
    /// the oblique camera looks at it from 35 degrees to its right, so that the rollouts are
    /// in front of the links rather than behind them.
    pub fn framing(min: [f64; 3], max: [f64; 3], facing: [f64; 2]) -> Self {
        let target = [0, 1, 2].map(|i| 0.5 * (min[i] + max[i]));
        let half = [0, 1, 2].map(|i| 0.5 * (max[i] - min[i]).max(0.0));
        let planar = half[2] <= 0.01 * half[0].max(half[1]);
        if planar {
            // Straight down, x to the right and y up the picture: a plane seen head-on is drawn
            // to one scale (no perspective), walls as their footprints. The picture is wider
            // than tall: fit the height (y) and the width (x) at 16:9.
            let fit = half[1].max(half[0] * 9.0 / 16.0).max(1e-3);
            let d = 1.2 * fit / (FOV_Y / 2.0).tan();
            return Self {
                position: [target[0], target[1], target[2] + d],
                target,
                up: [0.0, 1.0, 0.0],
            };
        }
        let radius = half.iter().map(|h| h * h).sum::<f64>().sqrt().max(1e-3);
        let d = 1.1 * radius / (FOV_Y / 2.0).sin();
        let norm = facing[0].hypot(facing[1]);
        let (fx, fy) = if norm > 1e-9 {
            (facing[0] / norm, facing[1] / norm)
        } else {
            (1.0, 0.0)
        };
        let (s, c) = (-35f64).to_radians().sin_cos();
        let dir = [fx * c - fy * s, fx * s + fy * c, 0.6];
        let n = dir.iter().map(|v| v * v).sum::<f64>().sqrt();
        Self {
            position: [0, 1, 2].map(|i| target[i] + d * dir[i] / n),
            target,
            up: [0.0, 0.0, 1.0],
        }
    }
}

/// The layout, with the 3-D view's camera at `eye`: the messages of one blueprint store and
/// the command that activates it.
pub fn blueprint(
    channels: &[String],
    eye: &Eye,
) -> Result<(Vec<LogMsg>, BlueprintActivationCommand)> {
    let fail = |e: &dyn std::fmt::Display| Error::Recording(format!("blueprint: {e}"));
    // The root is the view's space (its transform to `world` stretches a planar picture).
    let world: ContainerLike = Spatial3DView::new("world")
        .with_origin("/")
        .with_contents(["/world/**"])
        .into();
    let ContainerLike::View(view) = &world else {
        unreachable!("a spatial view is a view")
    };
    let eye_path = format!("{}/EyeControls3D", view.blueprint_path());
    // Opened, the recording shows its last step (and follows a live one); the side panels are
    // folded away so that the world has the room.
    let layout = Blueprint::new(
        Horizontal::new([world, Vertical::new(plots(channels)).into()])
            .with_column_shares([3.0, 2.0]),
    )
    .with_time_panel(
        TimePanel::new()
            .with_timeline("step")
            .with_play_state(PlayState::Following),
    )
    .with_blueprint_panel(BlueprintPanel::from_state(PanelState::Collapsed))
    .with_selection_panel(SelectionPanel::from_state(PanelState::Collapsed));

    // The SDK writes a blueprint as its own store; catch its messages.
    let (capture, storage) = RecordingStreamBuilder::new("pathint")
        .memory()
        .map_err(|e| fail(&e))?;
    layout
        .send(&capture, BlueprintActivation::default())
        .map_err(|e| fail(&e))?;
    let mut msgs = storage.take();
    let command = msgs
        .iter()
        .find_map(|m| match m {
            LogMsg::BlueprintActivationCommand(c) => Some(c.clone()),
            _ => None,
        })
        .ok_or_else(|| fail(&"the SDK sent no activation"))?;
    msgs.retain(|m| {
        m.store_id() == &command.blueprint_id && !matches!(m, LogMsg::BlueprintActivationCommand(_))
    });

    // The camera, in the same store.
    let (store, extra) = RecordingStreamBuilder::new("pathint")
        .recording_id(command.blueprint_id.recording_id().clone())
        .blueprint()
        .memory()
        .map_err(|e| fail(&e))?;
    store.set_time_sequence("blueprint", 0);
    let f = |v: [f64; 3]| v.map(|x| x as f32);
    store
        .log(
            eye_path,
            &EyeControls3D::new()
                .with_position(f(eye.position))
                .with_look_target(f(eye.target))
                .with_eye_up(f(eye.up)),
        )
        .map_err(|e| fail(&e))?;
    msgs.extend(
        extra
            .take()
            .into_iter()
            .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
    );
    Ok((msgs, command))
}

/// One plot per scalar, and one for the control channels.
fn plots(channels: &[String]) -> Vec<ContainerLike> {
    let mut plots: Vec<ContainerLike> = [
        (entity::COST_TO_GO, "cost-to-go J"),
        (entity::ESS, "effective sample size"),
        (entity::PARETO_K, "weight tail shape k"),
        (entity::ALIVE_FRACTION, "alive fraction"),
        (entity::COST, "cost so far"),
    ]
    .into_iter()
    .map(|(path, name)| {
        TimeSeriesView::new(name)
            .with_origin(format!("/{path}"))
            .into()
    })
    .collect();
    if !channels.is_empty() {
        plots.push(
            TimeSeriesView::new("control u")
                .with_origin(format!("/{}", entity::CONTROL))
                .into(),
        );
    }
    plots
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_box_is_seen_straight_down_and_fits_the_picture() {
        let eye = Eye::framing([0.0, -8.0, 0.0], [2.0, 8.0, 0.0], [1.0, 0.0]);
        assert_eq!(eye.target, [1.0, 0.0, 0.0]);
        // y up the picture, x to the right.
        assert_eq!(eye.up, [0.0, 1.0, 0.0]);
        assert_eq!(&eye.position[..2], &[1.0, 0.0]);
        // The half height 8 fills 1/1.2 of the half picture.
        let seen = (eye.position[2] * (FOV_Y / 2.0).tan()) / 1.2;
        assert!((seen - 8.0).abs() < 1e-9, "{seen}");
    }

    #[test]
    fn a_solid_box_is_seen_obliquely_from_outside_its_sphere() {
        let eye = Eye::framing([-0.5, -0.5, 0.0], [0.5, 0.5, 1.0], [1.0, 0.0]);
        let r = (3.0f64 * 0.25).sqrt();
        let d: f64 = (0..3)
            .map(|i| (eye.position[i] - eye.target[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(d > r / (FOV_Y / 2.0).sin(), "{d}");
        // Facing +x, from 35 degrees to the right of it (-y) and above.
        assert!(eye.position[0] > 0.0 && eye.position[1] < 0.0 && eye.position[2] > 0.5);
        let side = (eye.position[1] / eye.position[0]).atan().to_degrees();
        assert!((side + 35.0).abs() < 1e-9, "{side}");
        assert_eq!(eye.up, [0.0, 0.0, 1.0]);
    }

    #[test]
    fn the_blueprint_is_one_store_with_the_camera_in_it() {
        let eye = Eye::framing([0.0; 3], [1.0; 3], [0.0, 1.0]);
        let (msgs, command) = blueprint(&["y".to_string()], &eye).unwrap();
        assert!(msgs.iter().all(|m| m.store_id() == &command.blueprint_id));
        assert!(msgs.iter().any(|m| matches!(m, LogMsg::SetStoreInfo(_))));
        assert!(command.make_active);
    }
}
