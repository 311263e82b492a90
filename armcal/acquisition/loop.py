"""The one acquisition loop: aim a picture step, take it, judge it, re-aim and retake until it
is good or the step must fail. The runner (real or simulated devices) and the simulated fast
path (synthetic or rendered pictures straight from the simulated world) both run it; they
differ only in how they move and take a picture (`PictureTaker`)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from armcal.acquisition.centring import Centring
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
    no light is taken once more, then the lights are searched for in a widening pattern; an
    off-centre picture is re-aimed; an ambiguous one (part of the line hidden, the spots
    fitting the pattern several ways) is aimed by each labelling in turn until the picture
    taken there agrees with it. Raises AcquisitionError, saying what was tried, when the
    attempts are used up."""
    joints = centring.joints_for(step)
    attempt, empty_pictures, searched = 1, 0, False
    while True:
        taker.move(step, joints)
        picture = taker.take(step, joints)
        if picture.guesses:
            joints, picture = _resolve(step, joints, picture, centring, taker, labeller,
                                       on_retake)
        observation = picture.observation
        if not observation.targets:
            empty_pictures += 1
            if empty_pictures == 1:
                on_retake("no light in the picture; taking it again")
                continue
            if not searched:
                searched = True
                joints, picture = _search(step, joints, centring, taker, labeller, on_retake)
                observation = picture.observation
        verdict = centring.judge(step, joints, observation, attempt)
        if verdict.accept:
            if labeller is not None:
                labeller.remember(step, joints, picture.labels)
            return observation
        if verdict.joints_rad is None:
            raise AcquisitionError(verdict.reason)
        on_retake("re-aiming the camera at the lights")
        joints, attempt = verdict.joints_rad, attempt + 1


def _degrees(joints_rad: FloatArray) -> str:
    return ", ".join(f"{v:.2f}" for v in np.degrees(joints_rad))


def _resolve(step: Step, joints: FloatArray, picture: Picture, centring: Centring,
             taker: PictureTaker, labeller: LightLabeller | None,
             on_retake: Callable[[str], None]) -> tuple[FloatArray, Picture]:
    """An ambiguous picture (its spots fit the line's pattern in several ways) made plain: for
    each labelling, aim as if it were right and take a picture, labelled by tracking from that
    labelling; the first whose picture agrees with it (every light it puts well inside the
    view is there) wins. (its joints, its picture)."""
    line = centring.line_of(step)
    tried = []
    for guess in picture.guesses:
        names = "+".join(sorted(guess))
        pixels = {i: np.array([spot.x, spot.y]) for i, spot in guess.items()}
        aim = centring.recentre(step, joints, pixels)
        if labeller is None:
            tried.append(f"{names}: no labeller to check it")
            continue
        saved = labeller.state()
        labeller.remember_pixels(step, joints, pixels)
        on_retake(f"part of the line is hidden; aiming as if the lights in view were {names}")
        try:
            taker.move(step, aim)
        except AcquisitionError as error:
            labeller.restore(saved)
            tried.append(f"{names}: {error}")
            continue
        seen = taker.take(step, aim)
        if seen.guesses:
            problem = "its spots fit the line several ways again"
        elif not seen.observation.targets:
            problem = "no light of the line in view there"
        else:
            problem = labeller.contradiction(step, aim, seen.labels)
        if not problem:
            labeller.remember(step, aim, seen.labels)
            return aim, seen
        labeller.restore(saved)
        tried.append(f"{names}: {problem}")
    raise AcquisitionError(
        f"{step.id}: lights of line {step.reference} ({', '.join(line)}) out of view at joints "
        f"{_degrees(joints)} deg: the {len(picture.guesses[0])} in view fit the line in "
        f"{len(picture.guesses)} ways and aiming by each did not settle it "
        f"({'; '.join(tried)}); check the rig and the nominal model")


def _search(step: Step, joints: FloatArray, centring: Centring, taker: PictureTaker,
            labeller: LightLabeller | None,
            on_retake: Callable[[str], None]) -> tuple[FloatArray, Picture]:
    """No light where the plan expects the step's lights: look around the pose in a widening
    pattern (Centring.search_aims) until a picture shows some. (its joints, its picture).
    Raises AcquisitionError naming how far it looked."""
    aims = centring.search_aims(step, joints)
    refused = 0
    for number, aim in enumerate(aims, start=1):
        on_retake(f"no light in view; searching around the pose ({number} of {len(aims)})")
        try:
            taker.move(step, aim)
        except AcquisitionError:
            refused += 1  # beyond the driver's own limits: look elsewhere
            continue
        picture = taker.take(step, aim)
        if picture.guesses:
            return _resolve(step, aim, picture, centring, taker, labeller, on_retake)
        if picture.observation.targets:
            return aim, picture
    widest = max((float(np.max(np.abs(np.degrees(a - joints)))) for a in aims), default=0.0)
    missing = ", ".join(step.targets)
    raise AcquisitionError(
        f"{step.id}: light {missing} out of view at joints {_degrees(joints)} deg (no expected "
        f"light in the picture) and not found by searching {len(aims) - refused} aims up to "
        f"{widest:.1f} deg around it{f' ({refused} more refused by the robot)' if refused else ''}"
        "; check that the lights are on, the rig and the nominal model")
