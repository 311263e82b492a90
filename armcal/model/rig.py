"""The rig: the camera model, its mount on the tool (the nominal guess) and the references.

File `armcal.rig/1` (JSON, mm and degrees):

    {"format": "armcal.rig/1",
     "camera": "thesis" | "hd" | {an armcal.camera/1 object},
     "mount": {"offset_mm": [x, y, z], "roll_deg": r, "pitch_deg": p, "yaw_deg": y},
     "references": [{"name": "A", "kind": "plumb" | "cross", "x_mm": .., "y_mm": ..,
                     "heights_mm": [..], "position_sigma_mm": 5, "height_sigma_mm": 1,
                     cross only: "horizontal_height_mm", "horizontal_half_span_mm",
                     "azimuth_deg"}]}
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final

from armcal.base.errors import InputError
from armcal.base.files import write_json_atomic
from armcal.model.camera import CameraFileError, CameraModel, CameraMount
from armcal.model.presets import camera_model
from armcal.model.targets import (
    DEFAULT_HEIGHT_SIGMA_MM,
    DEFAULT_POSITION_SIGMA_MM,
    Reference,
    Target,
    all_targets,
)

RIG_FORMAT: Final = "armcal.rig/1"


class RigFileError(InputError):
    """A rig file that cannot be used, naming the file, the field and the value."""


@dataclass(frozen=True)
class Rig:
    camera: CameraModel
    mount: CameraMount = field(default_factory=CameraMount)
    references: tuple[Reference, ...] = ()
    camera_preset: str | None = None  # the preset's name when the camera is one
    # The parameters that made each reference, kept so the file round-trips.
    reference_specs: tuple[dict[str, Any], ...] = ()

    @property
    def targets(self) -> tuple[Target, ...]:
        return all_targets(self.references)

    def reference(self, name: str) -> Reference:
        for reference in self.references:
            if reference.name == name:
                return reference
        raise KeyError(f"the rig has no reference {name!r}; it has "
                       f"{[r.name for r in self.references]}")

    def with_camera(self, camera: CameraModel, preset: str | None = None) -> Rig:
        return replace(self, camera=camera, camera_preset=preset)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": RIG_FORMAT,
            "camera": self.camera_preset if self.camera_preset else self.camera.to_dict(),
            "mount": {
                "offset_mm": list(self.mount.offset_mm),
                "roll_deg": math.degrees(self.mount.roll),
                "pitch_deg": math.degrees(self.mount.pitch),
                "yaw_deg": math.degrees(self.mount.yaw),
            },
            "references": [dict(spec) for spec in self.reference_specs],
        }

    def save(self, path: str | Path) -> None:
        write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> Rig:
        source = str(path)
        try:
            document = json.loads(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise RigFileError(f"{source}: file not found; check the path") from None
        except json.JSONDecodeError as error:
            raise RigFileError(f"{source}: is not valid JSON (line {error.lineno}: "
                               f"{error.msg})") from None
        return cls.from_dict(document, source=source)

    @classmethod
    def from_dict(cls, document: Any, *, source: str = "<rig>") -> Rig:
        if not isinstance(document, dict):
            raise RigFileError(f"{source}: expected a JSON object")
        if document.get("format") != RIG_FORMAT:
            raise RigFileError(f"{source}: field 'format': expected {RIG_FORMAT!r}, got "
                               f"{document.get('format')!r}")
        camera_value = document.get("camera", "thesis")
        try:
            if isinstance(camera_value, str):
                camera, preset = camera_model(camera_value), camera_value
            else:
                camera = CameraModel.from_dict(camera_value, source=f"{source} camera")
                preset = None
        except CameraFileError as error:
            raise RigFileError(f"{source}: field 'camera': {error}") from None
        mount_value = document.get("mount", {})
        if not isinstance(mount_value, dict):
            raise RigFileError(f"{source}: field 'mount': expected a JSON object")
        offset = mount_value.get("offset_mm", [0.0, 0.0, 0.0])
        _check_numbers(source, "mount.offset_mm", offset, 3)
        angles = {}
        for key in ("roll_deg", "pitch_deg", "yaw_deg"):
            value = mount_value.get(key, 0.0)
            _check_numbers(source, f"mount.{key}", [value], 1)
            angles[key] = math.radians(value)
        mount = CameraMount((float(offset[0]), float(offset[1]), float(offset[2])),
                            angles["roll_deg"], angles["pitch_deg"], angles["yaw_deg"])
        specs = document.get("references", [])
        if not isinstance(specs, list):
            raise RigFileError(f"{source}: field 'references': expected a list")
        references = tuple(_reference(source, f"references[{i}]", spec)
                           for i, spec in enumerate(specs))
        ids = [t.id for r in references for t in r.targets]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise RigFileError(f"{source}: field 'references': duplicate target ids {duplicates}; "
                               "give each reference its own name")
        return cls(camera, mount, references, preset, tuple(dict(s) for s in specs))


def _check_numbers(source: str, field_path: str, value: Any, count: int) -> None:
    if (not isinstance(value, list) or len(value) != count
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                       for v in value)):
        shown = value[0] if count == 1 and isinstance(value, list) else value
        raise RigFileError(f"{source}: field '{field_path}': expected "
                           f"{'a finite number' if count == 1 else f'{count} finite numbers'}, "
                           f"got {shown!r}")


def _reference(source: str, path: str, spec: Any) -> Reference:
    if not isinstance(spec, dict):
        raise RigFileError(f"{source}: field '{path}': expected a JSON object")
    name = spec.get("name")
    if not isinstance(name, str) or not name:
        raise RigFileError(f"{source}: field '{path}.name': expected a non-empty string")
    kind = spec.get("kind", "plumb")
    if kind not in ("plumb", "cross"):
        raise RigFileError(f"{source}: field '{path}.kind': expected 'plumb' or 'cross', got "
                           f"{kind!r}")
    for key in ("x_mm", "y_mm"):
        _check_numbers(source, f"{path}.{key}", [spec.get(key)], 1)
    heights = spec.get("heights_mm")
    if not isinstance(heights, list) or len(heights) < 2:
        raise RigFileError(f"{source}: field '{path}.heights_mm': expected at least two light "
                           f"heights, got {heights!r}")
    _check_numbers(source, f"{path}.heights_mm", heights, len(heights))
    sigmas = {}
    for key, default in (("position_sigma_mm", DEFAULT_POSITION_SIGMA_MM),
                         ("height_sigma_mm", DEFAULT_HEIGHT_SIGMA_MM)):
        value = spec.get(key, default)
        _check_numbers(source, f"{path}.{key}", [value], 1)
        if value <= 0:
            raise RigFileError(f"{source}: field '{path}.{key}': must be positive, got {value}")
        sigmas[key] = float(value)
    if kind == "plumb":
        return Reference.plumb_line(name, spec["x_mm"], spec["y_mm"], heights, **sigmas)
    for key in ("horizontal_height_mm", "horizontal_half_span_mm", "azimuth_deg"):
        _check_numbers(source, f"{path}.{key}", [spec.get(key)], 1)
    return Reference.cross(
        name, spec["x_mm"], spec["y_mm"], heights,
        horizontal_height_mm=spec["horizontal_height_mm"],
        horizontal_half_span_mm=spec["horizontal_half_span_mm"],
        azimuth_rad=math.radians(spec["azimuth_deg"]), **sigmas)
