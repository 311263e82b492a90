"""Which spot is which light: tracking a line's lights from the previous picture of the same
turn (or line), and, where there is none, every shift and turn of the nominal pattern onto the
spots; and whether a picture contradicts the labelling it was tracked from."""

from __future__ import annotations

import math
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
# How far a line's image may be turned (a camera rolled by misaligned wrist axes and its
# mount) and scaled (the distance to the line) from the nominal model's, for labelling.
MAX_PATTERN_TURN_RAD: Final = math.radians(15.0)
MAX_PATTERN_SCALE: Final = 0.15  # |ln(scale)|
TRACKING_GATE_FRACTION: Final = 0.04  # of the picture's size, for lights tracked in a group
# A remembered picture: the joints it was taken at (rad) and each labelled light's pixel.
Reference = tuple[FloatArray, dict[str, FloatArray]]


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
        self.references: dict[str, Reference] = {}
        self.by_line: dict[str, Reference] = {}

    def line(self, step: Step) -> tuple[str, ...]:
        return self.centring.line_of(step)

    def label(self, step: Step, joints: FloatArray, spots: list[AveragedSpot]
              ) -> tuple[dict[str, AveragedSpot], list[dict[str, AveragedSpot]]]:
        """(labels, the equally good labellings when they are ambiguous, else [])."""
        predicted = self.tracked_pixels(step, joints)
        if predicted is not None:
            moved = {i: (float(p[0]), float(p[1])) for i, p in predicted.items()}
            tracked = associate(spots, moved, gate_px=self.tracking_gate_px).by_id()
            if len(tracked) == len(spots):
                return tracked, []
        # No reference, or the arm moved too far for tracking (e.g. into Fig. 4-4's pose).
        return label_by_pattern(spots, self.centring.expected_pixels(step, self.line(step), joints),
                              self.size)

    def tracked_pixels(self, step: Step, joints: FloatArray) -> dict[str, FloatArray] | None:
        """Where each light of the step's line is at `joints`, from the group's previous
        picture, else the latest picture of the same line (the nominal model predicts the
        change of the image well when the arm has moved little since); None without either,
        or when the camera has turned so far since that picture that the offset it showed
        from the nominal model no longer carries over (`_offset_carries`)."""
        reference = self.references.get(group_of(step)) or self.by_line.get(step.reference)
        if reference is None:
            return None
        line = self.line(step)
        now = self.centring.expected_pixels(step, line, joints)
        reference_joints, reference_pixels = reference
        before = self.centring.expected_pixels(step, line, reference_joints)
        offset = np.mean([reference_pixels[i] - before[i] for i in reference_pixels], axis=0)
        if not self._offset_carries(offset, reference_joints, joints):
            return None
        return {i: (reference_pixels[i] if i in reference_pixels else before[i] + offset)
                + now[i] - before[i] for i in line}

    def _offset_carries(self, offset_px: FloatArray, before: FloatArray,
                        now: FloatArray) -> bool:
        """Whether an image offset from the nominal model seen at joints `before` still holds
        at `now` within half the tracking gate. When the camera rolls about its optical axis
        between the pictures, the offset turns with the image and moves by about its length
        times the roll (a designed plan may roll the camera half a turn between two pictures
        of a line); panning and tilting keep it (the thesis's pictures of an axis)."""
        turn = self.centring.camera_pose(before)[:3, :3].T @ self.centring.camera_pose(now)[:3, :3]
        roll = abs(math.atan2(turn[1, 0], turn[0, 0]))
        return float(np.hypot(*offset_px)) * roll <= self.tracking_gate_px / 2

    def contradiction(self, step: Step, joints: FloatArray,
                      labels: Mapping[str, AveragedSpot]) -> str:
        """Why the picture at `joints` contradicts the reference it was labelled from: a light
        that the reference puts well inside the picture (by more than the tracking gate) and
        that is not there. Empty when it does not."""
        predicted = self.tracked_pixels(step, joints) or {}
        width, height = self.size
        margin = self.tracking_gate_px
        absent = [i for i, (x, y) in predicted.items() if i not in labels
                  and margin <= x < width - margin and margin <= y < height - margin]
        return (f"{', '.join(absent)} should be in view and {'is' if len(absent) == 1 else 'are'}"
                " not" if absent else "")

    def state(self) -> tuple[dict[str, Reference], dict[str, Reference]]:
        """The remembered pictures, to try a labelling and take it back (`restore`)."""
        return dict(self.references), dict(self.by_line)

    def restore(self, state: tuple[dict[str, Reference], dict[str, Reference]]) -> None:
        self.references, self.by_line = dict(state[0]), dict(state[1])

    def remember(self, step: Step, joints: FloatArray, labels: Mapping[str, AveragedSpot]) -> None:
        self.remember_pixels(step, joints, {i: np.array([s.x, s.y]) for i, s in labels.items()})

    def remember_pixels(self, step: Step, joints: FloatArray,
                        pixels: Mapping[str, FloatArray]) -> None:
        if not pixels:
            return
        entry = (joints.copy(), dict(pixels))
        self.references[group_of(step)] = entry
        self.by_line[step.reference] = entry


def label_by_pattern(spots: list[AveragedSpot], expected: Mapping[str, FloatArray],
                   size: tuple[int, int]
                   ) -> tuple[dict[str, AveragedSpot], list[dict[str, AveragedSpot]]]:
    """Which spot is which light when the model may be off by more than a light spacing:
    the expected pattern is moved onto the spots by every shift that puts a light on a spot
    and by every turn and scale (within MAX_PATTERN_TURN_RAD and MAX_PATTERN_SCALE) that puts
    two lights on two spots (a camera rolled by a misaligned wrist sees the line tilted); the
    placement explaining the most spots (and contradicted by the fewest lights expected deep
    inside the picture, `size` width and height px) wins, the smallest move of equals. (labels,
    the equally good labellings when they disagree and some lights are unseen, else [])."""
    width, height = size
    margin_x, margin_y = DEEP_INSIDE_FRACTION * width, DEEP_INSIDE_FRACTION * height
    ids = list(expected)
    pattern = np.array([expected[i] for i in ids], dtype=float).reshape(-1, 2)
    centre = pattern.mean(axis=0) if len(ids) else np.zeros(2)
    candidates: list[tuple[tuple[int, int], float, dict[str, AveragedSpot]]] = []
    for placed in _placements(pattern, np.array([[s.x, s.y] for s in spots], dtype=float)):
        moved = {key: (float(x), float(y)) for key, (x, y) in zip(ids, placed, strict=True)}
        matched = associate(spots, moved, gate_px=ASSOCIATION_GATE_PX).by_id()
        # A light predicted well inside the picture but not seen contradicts a placement.
        unseen_inside = sum(
            1 for key, (x, y) in moved.items() if key not in matched
            and margin_x <= x < width - margin_x and margin_y <= y < height - margin_y)
        candidates.append(((len(matched), -unseen_inside),
                           float(np.hypot(*(placed.mean(axis=0) - centre))), matched))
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


def _placements(pattern: FloatArray, spots: FloatArray) -> list[FloatArray]:
    """The expected pattern (n x 2 px) moved onto the spots (m x 2 px): shifted so that a light
    lies on a spot, and turned and scaled about one light so that two lights lie on two spots
    (kept when the turn and the scale are within what a misaligned camera shows)."""
    placements = [pattern + (spot - light) for spot in spots for light in pattern]
    if len(pattern) < 2 or len(spots) < 2:
        return placements
    relative = pattern[:, 0] + 1j * pattern[:, 1]
    for a in range(len(pattern)):
        for b in range(len(pattern)):
            if a == b:
                continue
            along_pattern = complex(*(pattern[b] - pattern[a]))
            if along_pattern == 0:
                continue
            for k in range(len(spots)):
                for m in range(len(spots)):
                    if k == m:
                        continue
                    ratio = complex(*(spots[m] - spots[k])) / along_pattern
                    if (abs(np.angle(ratio)) > MAX_PATTERN_TURN_RAD
                            or abs(np.log(abs(ratio))) > MAX_PATTERN_SCALE):
                        continue
                    turned = (relative - relative[a]) * ratio
                    placements.append(np.column_stack([turned.real, turned.imag]) + spots[k])
    return placements
