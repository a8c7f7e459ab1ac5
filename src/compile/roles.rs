//! Muscle roles: a muscle that declares `flexes JOINT` or `extends JOINT`
//! must do so over the joint's whole range. The moment arm's sign decides
//! (it is -dl/dq, positive when the muscle drives the coordinate up), read
//! against the joint's `flexion increases|decreases`. A quadriceps drawn
//! behind the knee centre is then an error, not a flexor nobody noticed.

use super::Ctx;
use super::sanity::SampleTapes;
use crate::diag::Diagnostic;
use crate::syntax::ast::MuscleRole;
use crate::units::Dim;

impl Ctx<'_> {
    pub(super) fn check_roles(&mut self) {
        let file = self.file;
        for m in &file.muscles {
            for role in &m.roles {
                self.check_role(&m.name.name, role);
            }
        }
    }

    fn check_role(&mut self, muscle: &str, role: &MuscleRole) {
        let what = if role.flexes { "flex" } else { "extend" };
        let Some(ji) = self
            .file
            .joints
            .iter()
            .position(|j| j.name.name == role.joint.name)
        else {
            self.push(
                Diagnostic::error(format!(
                    "muscle `{muscle}` is declared to {what} `{}`, which is no joint of the model",
                    role.joint.name
                ))
                .at(role.joint.span),
            );
            return;
        };
        let Some((increases, _)) = self.file.joints[ji].flexion else {
            self.push(
                Diagnostic::error(format!(
                    "muscle `{muscle}` is declared to {what} `{}`, but the joint does not say which way flexion goes",
                    role.joint.name
                ))
                .at(role.span)
                .help("add `flexion increases` or `flexion decreases` to the joint's block"),
            );
            return;
        };
        let (Some(i), Some(path)) = (
            self.coords.iter().position(|c| c.joint == ji),
            self.paths.iter().find(|p| p.muscle == muscle).cloned(),
        ) else {
            return;
        };
        // The sign the arm must have: flexing raises the coordinate or not.
        let want = if role.flexes == increases { 1.0 } else { -1.0 };
        let mut tapes = SampleTapes::new(self, &[path.arms[i]]);
        let wrong = self.samples().into_iter().find_map(|q| {
            let arm = self.eval_at(&mut tapes, &q)[0];
            (arm.is_finite() && !(arm * want > 0.0)).then_some((q, arm))
        });
        if let Some((q, arm)) = wrong {
            let (unit, scale) = if self.coord_dim(i) == Dim::ANGLE {
                ("mm", 1e3)
            } else {
                ("", 1.0)
            };
            let does = if arm == 0.0 {
                "does neither there".to_string()
            } else if (arm > 0.0) == increases {
                "flexes there".to_string()
            } else {
                "extends there".to_string()
            };
            self.push(
                Diagnostic::error(format!(
                    "muscle `{muscle}` is declared to {what} `{}`, but its moment arm about `{}` is {:+.2} {unit} at {} (it {does})",
                    role.joint.name,
                    self.coords[i].name,
                    arm * scale,
                    self.show_coords(&q)
                ))
                .at(role.span)
                .help("its path runs on the other side of the joint centre there: check the attachment points and the wrapping side"),
            );
        }
    }
}
