"""The one acquisition loop: aim a picture step, take it, judge it, re-aim and retake until it
is good or the step must fail. The runner (real or simulated devices) and the simulated fast
path (synthetic or rendered pictures straight from the simulated world) both run it; they
differ only in how they move and take a picture (`PictureTaker`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from armcal.acquisition.centring import MAX_ATTEMPTS, Centring
from armcal.acquisition.labelling import LightLabeller
from armcal.base.transforms import FloatArray
from armcal.imaging.detection import AveragedSpot
from armcal.imaging.observation import Observation
from armcal.procedure.plan import Step


class AcquisitionError(RuntimeError):
    """A picture step that could not be completed, with a reason the user can act on."""


@dataclass(frozen=True)
class Picture:
    """One picture taken for a step: its observation, and (when the lights were labelled from
    the spots) each light's spot and the equally good labellings when they are ambiguous."""

    observation: Observation
    labels: Mapping[str, AveragedSpot] = field(default_factory=dict)
    guesses: tuple[Mapping[str, AveragedSpot], ...] = ()


class PictureTaker(Protocol):
    def move(self, step: Step, joints_rad: FloatArray) -> None:
        """Bring the arm to `joints_rad` for the step (raises AcquisitionError if it cannot)."""

    def take(self, step: Step, joints_rad: FloatArray) -> Picture:
        """The step's picture at the pose `joints_rad` was commanded to."""


def acquire_step(step: Step, centring: Centring, taker: PictureTaker, *,
                 labeller: LightLabeller | None = None,
                 on_retake: Callable[[str], None] = lambda reason: None) -> Observation:
    """The step's accepted observation: aimed by `centring`, taken by `taker`; a picture with
    no light is taken once more, an off-centre one re-aimed, an ambiguous one (part of the line
    hidden, the spots fitting the pattern several ways) aimed by each labelling in turn.
    Raises AcquisitionError when the attempts are used up."""
    joints = centring.joints_for(step)
    attempt, empty_pictures, guesses_tried = 1, 0, 0
    while True:
        taker.move(step, joints)
        picture = taker.take(step, joints)
        if picture.guesses:
            if attempt >= MAX_ATTEMPTS:
                line = labeller.line(step) if labeller is not None else step.targets
                raise AcquisitionError(
                    f"{step.id}: lights of line {step.reference} ({', '.join(line)}) out of "
                    f"view at joints {', '.join(f'{v:.2f}' for v in np.degrees(joints))} deg: "
                    f"the {len(picture.guesses[0])} in view fit the line in "
                    f"{len(picture.guesses)} ways; check the rig and the nominal model")
            guess = picture.guesses[guesses_tried % len(picture.guesses)]
            guesses_tried += 1
            on_retake("part of the line is hidden; aiming again")
            pixels = {i: np.array([spot.x, spot.y]) for i, spot in guess.items()}
            joints, attempt = centring.recentre(step, joints, pixels), attempt + 1
            continue
        observation = picture.observation
        if not observation.targets:
            empty_pictures += 1
            if empty_pictures == 1:
                on_retake("no light in the picture; taking it again")
                continue
        verdict = centring.judge(step, joints, observation, attempt)
        if verdict.accept:
            if labeller is not None:
                labeller.remember(step, joints, picture.labels)
            return observation
        if verdict.joints_rad is None:
            raise AcquisitionError(verdict.reason)
        on_retake("re-aiming the camera at the lights")
        joints, attempt = verdict.joints_rad, attempt + 1
