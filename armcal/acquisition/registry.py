"""Drivers are plugins: found through the entry-point groups `armcal.robots` and
`armcal.cameras` (the built-in drivers register the same way, in pyproject.toml). The core
never imports a driver module by name; a plugin that fails to load is skipped and its reason
kept for `armcal devices`."""

from __future__ import annotations

import inspect
import logging
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Final, Literal

from armcal.base.errors import InputError

ROBOT_GROUP: Final = "armcal.robots"
CAMERA_GROUP: Final = "armcal.cameras"
DriverKind = Literal["robot", "camera"]


log = logging.getLogger("armcal.acquisition.registry")


class DriverError(InputError):
    """An unknown or broken driver, naming what is available."""


@dataclass(frozen=True)
class DriverInfo:
    name: str
    kind: DriverKind
    target: str  # module:attribute
    loaded: bool
    reason: str = ""
    factory: Any = None


def _group(kind: DriverKind) -> str:
    return ROBOT_GROUP if kind == "robot" else CAMERA_GROUP


def available(kind: DriverKind) -> list[DriverInfo]:
    """Every registered driver of a kind, loaded if possible (with the reason when not)."""
    drivers = []
    point: EntryPoint
    for point in sorted(entry_points(group=_group(kind)), key=lambda p: p.name):
        try:
            factory = point.load()
        except Exception as error:  # a broken plugin must not break the application
            reason = f"{type(error).__name__}: {error}"
            log.warning("the %s driver %r (%s) failed to load and is skipped: %s", kind,
                        point.name, point.value, reason)
            drivers.append(DriverInfo(point.name, kind, point.value, False, reason))
            continue
        drivers.append(DriverInfo(point.name, kind, point.value, True, factory=factory))
    return drivers


def create(kind: DriverKind, name: str, **options: Any) -> Any:
    """Instantiate driver `name` with keyword options (e.g. world=..., address=...)."""
    drivers = {info.name: info for info in available(kind)}
    info = drivers.get(name)
    if info is None:
        names = ", ".join(sorted(drivers)) or "none installed"
        raise DriverError(f"unknown {kind} driver {name!r}; available: {names}")
    if not info.loaded:
        raise DriverError(f"the {kind} driver {name!r} failed to load: {info.reason}")
    return info.factory(**options)


@dataclass(frozen=True)
class DriverParameter:
    name: str
    default: str  # "" when required
    annotation: str


def parameters(info: DriverInfo) -> list[DriverParameter]:
    """The keyword options a driver takes (from its constructor's signature)."""
    if not info.loaded:
        return []
    try:
        signature = inspect.signature(info.factory)
    except (TypeError, ValueError):
        return []
    found = []
    for parameter in signature.parameters.values():
        if parameter.kind in (parameter.VAR_KEYWORD, parameter.VAR_POSITIONAL):
            continue
        default = "" if parameter.default is parameter.empty else repr(parameter.default)
        annotation = "" if parameter.annotation is parameter.empty else str(
            parameter.annotation)
        found.append(DriverParameter(parameter.name, default, annotation))
    return found
