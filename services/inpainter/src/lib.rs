//! The inpainter stage's library: the coarse, hand-made gripper mask (as in the paper, never
//! simulator truth) and the inpainting backends: reprojection from earlier frames
//! ([`reproject`]) and an ONNX inpainting model ([`learned`]), alone or over what
//! reprojection could not see.

pub mod fingers;
pub mod learned;
pub mod mask;
pub mod node;
pub mod reproject;

use shm_types::{TaskGoal, GOAL_FLAG_NO_INPAINT, GOAL_FLAG_OBSERVED_TOOL};

/// What the current task goal asks of the inpainter.
///
/// A new goal starts a new task, possibly in another place (in simulation, after a
/// `sim/reset`, in another world): the frame history is dropped then, so that no earlier
/// task's view is painted into this one. A goal with [`GOAL_FLAG_NO_INPAINT`] (the paper's
/// "SVM without inpainting") gets its frames passed through, as the `passthrough` backend
/// would, so one running pipeline can evaluate both methods. A goal with
/// [`GOAL_FLAG_OBSERVED_TOOL`] (`svm+tool`) gets the fingers measured in its raw frames.
#[derive(Clone, Copy, Debug, Default)]
pub struct GoalWatch {
    goal_id: u64,
    no_inpaint: bool,
    observed_tool: bool,
    push: bool,
}

impl GoalWatch {
    /// Takes the newest goal; true when it is a new one (the history must be dropped).
    pub fn on_goal(&mut self, goal: &TaskGoal) -> bool {
        if goal.goal_id == self.goal_id {
            return false;
        }
        self.goal_id = goal.goal_id;
        self.no_inpaint = goal.goal_id != 0 && goal.flags & GOAL_FLAG_NO_INPAINT != 0;
        self.observed_tool = goal.goal_id != 0 && goal.flags & GOAL_FLAG_OBSERVED_TOOL != 0;
        self.push = goal.interaction == shm_types::Interaction::Push.code();
        true
    }

    /// Whether the goal asks for the fingers to be measured.
    pub fn observe_tool(&self) -> bool {
        self.observed_tool
    }

    /// The part of the gripper the goal's tool is (a push's rod, or the fingers).
    pub fn tool_part(&self) -> crate::fingers::ToolPart {
        if self.push {
            crate::fingers::ToolPart::PushTool
        } else {
            crate::fingers::ToolPart::Fingers
        }
    }

    /// Whether frames are to be painted (false while a no-inpaint goal runs).
    pub fn inpaint(&self) -> bool {
        !self.no_inpaint
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn goal(goal_id: u64, flags: u32) -> TaskGoal {
        TaskGoal {
            goal_id,
            flags,
            ..TaskGoal::default()
        }
    }

    #[test]
    fn a_new_goal_drops_the_history_and_sets_the_mode() {
        let mut w = GoalWatch::default();
        assert!(w.inpaint(), "paints before any goal");
        assert!(w.on_goal(&goal(1, 0)));
        assert!(!w.on_goal(&goal(1, 0)), "the same goal again is not new");
        assert!(w.inpaint());
        assert!(w.on_goal(&goal(2, GOAL_FLAG_NO_INPAINT)));
        assert!(!w.inpaint(), "no-inpaint goal: frames pass through");
        assert!(w.on_goal(&goal(0, GOAL_FLAG_NO_INPAINT)), "cancel");
        assert!(w.inpaint(), "no goal: painting again");
        assert!(!w.observe_tool());
        assert!(w.on_goal(&goal(3, GOAL_FLAG_OBSERVED_TOOL)));
        assert!(
            w.inpaint() && w.observe_tool(),
            "svm+tool: painted, fingers measured"
        );
        assert!(w.on_goal(&goal(0, GOAL_FLAG_OBSERVED_TOOL)), "cancel");
        assert!(!w.observe_tool());
    }
}
