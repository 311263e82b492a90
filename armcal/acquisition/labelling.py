"""Which spot is which light: tracking a line's lights from the previous picture of the same
turn (or line), and, where there is none, every shift of the nominal pattern onto the spots."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

import numpy as np

from armcal.acquisition.centring import Centring, group_of
from armcal.base.transforms import FloatArray
from armcal.imaging.detection import AveragedSpot, associate
from armcal.model.rig import Rig
from armcal.procedure.plan import Step

ASSOCIATION_GATE_PX: Final = 12.0
DEEP_INSIDE_FRACTION: Final = 0.2
TRACKING_GATE_FRACTION: Final = 0.04  # of the picture's size, for lights tracked in a group


class LightLabeller:
    """Which spot is which light.

    Within a group of pictures (e.g. `shoulder.twist.*`) the arm moves by a known small amount,
    so each light is predicted from where it was in the group's previous picture plus the
    nominal model's change of its image: robust even when the nominal model is off by a light
    spacing. The first picture of a group has no such reference: every shift of the nominal
    pattern onto the spots is tried, and when two shifts explain the spots equally well the
    picture is declared ambiguous (the runner then re-centres without labels and retakes).
    """

    def __init__(self, centring: Centring, rig: Rig) -> None:
        self.centring = centring
        self.rig = rig
        intrinsics = rig.camera.intrinsics
        self.size = (intrinsics.width_px, intrinsics.height_px)
        self.tracking_gate_px = TRACKING_GATE_FRACTION * max(self.size)
        self.references: dict[str, tuple[FloatArray, dict[str, FloatArray]]] = {}
        self.by_line: dict[str, tuple[FloatArray, dict[str, FloatArray]]] = {}

    def line(self, step: Step) -> tuple[str, ...]:
        return tuple(t.id for t in self.rig.reference(step.reference).targets)

    def label(self, step: Step, joints: FloatArray, spots: list[AveragedSpot]
              ) -> tuple[dict[str, AveragedSpot], list[dict[str, AveragedSpot]]]:
        """(labels, the equally good labellings when they are ambiguous, else [])."""
        line = self.line(step)
        now = self.centring.expected_pixels(step, line, joints)
        # The group's previous picture, else the latest picture of the same line: the arm has
        # moved little since, so the nominal model predicts the change of the image well.
        reference = self.references.get(group_of(step)) or self.by_line.get(step.reference)
        if reference is not None:
            reference_joints, reference_pixels = reference
            before = self.centring.expected_pixels(step, line, reference_joints)
            offset = np.mean([reference_pixels[i] - before[i] for i in reference_pixels], axis=0)
            predicted = {i: (reference_pixels[i] if i in reference_pixels else before[i] + offset)
                         + now[i] - before[i] for i in line}
            moved = {i: (float(p[0]), float(p[1])) for i, p in predicted.items()}
            tracked = associate(spots, moved, gate_px=self.tracking_gate_px).by_id()
            if len(tracked) == len(spots):
                return tracked, []
        # No reference, or the arm moved too far for tracking (e.g. into Fig. 4-4's pose).
        return label_by_shift(spots, now, self.size)

    def remember(self, step: Step, joints: FloatArray, labels: Mapping[str, AveragedSpot]) -> None:
        self.remember_pixels(step, joints, {i: np.array([s.x, s.y]) for i, s in labels.items()})

    def remember_pixels(self, step: Step, joints: FloatArray,
                        pixels: Mapping[str, FloatArray]) -> None:
        if not pixels:
            return
        entry = (joints.copy(), dict(pixels))
        self.references[group_of(step)] = entry
        self.by_line[step.reference] = entry


def label_by_shift(spots: list[AveragedSpot], expected: Mapping[str, FloatArray],
                   size: tuple[int, int]
                   ) -> tuple[dict[str, AveragedSpot], list[dict[str, AveragedSpot]]]:
    """Which spot is which light when the model may be off by more than a light spacing:
    every shift of the expected pattern onto a spot is tried; the shift explaining the most
    spots (and contradicted by the fewest lights expected deep inside the picture, `size`
    width and height px) wins, the smallest of equals. (labels, the equally good labellings
    when they disagree and some lights are unseen, else [])."""
    width, height = size
    margin_x, margin_y = DEEP_INSIDE_FRACTION * width, DEEP_INSIDE_FRACTION * height
    candidates: list[tuple[tuple[int, int], float, dict[str, AveragedSpot]]] = []
    for spot in spots:
        for centre in expected.values():
            shift = np.array([spot.x, spot.y]) - centre
            moved = {key: (float(v[0] + shift[0]), float(v[1] + shift[1]))
                     for key, v in expected.items()}
            matched = associate(spots, moved, gate_px=ASSOCIATION_GATE_PX).by_id()
            # A light predicted well inside the picture but not seen contradicts a shift.
            unseen_inside = sum(
                1 for key, (x, y) in moved.items() if key not in matched
                and margin_x <= x < width - margin_x and margin_y <= y < height - margin_y)
            candidates.append(((len(matched), -unseen_inside), float(np.hypot(*shift)),
                               matched))
    if not candidates:
        return {}, []
    best_key = max(key for key, _, _ in candidates)
    best = sorted((c for c in candidates if c[0] == best_key), key=lambda c: c[1])
    distinct: dict[tuple[tuple[str, int], ...], dict[str, AveragedSpot]] = {}
    for _, _, matched in best:
        distinct.setdefault(tuple(sorted((k, id(v)) for k, v in matched.items())), matched)
    if len(distinct) > 1 and len(spots) < len(expected):
        return {}, list(distinct.values())
    return best[0][2], []
