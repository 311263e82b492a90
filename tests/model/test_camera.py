import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from armcal.base.transforms import rot_x, rot_y, rot_z, trans
from armcal.model.camera import (
    CameraFileError,
    CameraModel,
    CameraMount,
    Intrinsics,
    hd_camera,
    thesis_camera,
    thesis_camera_to_pixel,
    thesis_pixel_to_camera,
    world_to_camera,
)
from armcal.model.presets import camera_model
from armcal.model.rig import Rig, RigFileError
from armcal.model.targets import Reference

DISTORTED = CameraModel("test", Intrinsics(1280, 720, 1500.0, 1480.0, 650.0, 350.0,
                                           (-0.12, 0.03, 0.001, -0.0005, 0.002)))


def _points(rng: np.random.Generator, count: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-400, 400, count), rng.uniform(-250, 250, count),
                            rng.uniform(800, 3000, count)])


@pytest.mark.parametrize("camera", [DISTORTED, hd_camera(), thesis_camera()],
                         ids=lambda c: c.name)
def test_projection_matches_opencv(camera: CameraModel) -> None:
    points = _points(np.random.default_rng(1), 200)
    k = camera.intrinsics
    expected, _ = cv2.projectPoints(points, np.zeros(3), np.zeros(3), k.matrix,
                                    k.distortion_array)
    np.testing.assert_allclose(camera.project(points), expected.reshape(-1, 2), atol=1e-9)


def test_rays_invert_projection() -> None:
    points = _points(np.random.default_rng(2), 100)
    rays = DISTORTED.rays(DISTORTED.project(points))
    expected = points / np.linalg.norm(points, axis=1, keepdims=True)
    np.testing.assert_allclose(rays, expected, atol=1e-9)


def test_points_behind_give_nan_and_principal_point_is_centre() -> None:
    pixels = hd_camera().project([[0, 0, -100.0], [0, 0, 1000.0]])
    assert np.isnan(pixels[0]).all()
    np.testing.assert_allclose(pixels[1], [639.5, 359.5])
    inside = hd_camera().intrinsics.contains([[-0.5, 0], [1279.5, 719.5], [1280, 0]])
    assert inside.tolist() == [True, True, False]


def test_opencv_pixel_convention_axes() -> None:
    camera = hd_camera()
    right, down = camera.project([[10.0, 0, 1000.0], [0, 10.0, 1000.0]])
    assert right[0] > 639.5 and down[1] > 359.5


def test_thesis_linear_model_round_trip_and_focal_lengths() -> None:
    x_p, y_p = np.array([10.0, 256.0, 500.0]), np.array([5.0, 100.0, 130.0])
    for array in ("upper", "lower"):
        c_x, c_y = thesis_pixel_to_camera(x_p, y_p, 3000.0, array)  # type: ignore[arg-type]
        back = thesis_camera_to_pixel(c_x, c_y, 3000.0, array)  # type: ignore[arg-type]
        np.testing.assert_allclose(back, (x_p, y_p), atol=1e-9)
    # Far away the model is a pinhole with the preset's focal lengths: d(c_x/c_z)/dx_p.
    c_x, c_y = thesis_pixel_to_camera(np.array([255.0, 256.0]), np.array([100.0, 101.0]), 1e9)
    assert 1 / (c_x[0] - c_x[1]) * 1e9 == pytest.approx(thesis_camera().intrinsics.fx, rel=1e-6)
    assert 1 / (c_y[0] - c_y[1]) * 1e9 == pytest.approx(thesis_camera().intrinsics.fy, rel=1e-6)
    # The thesis's camera frame has x left and y up: a larger pixel x means a smaller c_x.
    assert c_x[1] < c_x[0] and c_y[1] < c_y[0]


def test_presets_and_unknown_preset() -> None:
    assert (thesis_camera().intrinsics.width_px, thesis_camera().intrinsics.height_px) == (512, 256)
    assert (hd_camera().intrinsics.width_px, hd_camera().intrinsics.height_px) == (1280, 720)
    assert thesis_camera().sensor.binary and not hd_camera().sensor.binary
    with pytest.raises(CameraFileError, match="unknown camera 'vga'"):
        camera_model("vga")


def test_camera_file_round_trip_and_errors() -> None:
    document = DISTORTED.to_dict()
    assert CameraModel.from_dict(json.loads(json.dumps(document))) == DISTORTED
    broken = dict(document, fx_px="wide")
    with pytest.raises(CameraFileError, match=r"'fx_px'.*\"wide\""):
        CameraModel.from_dict(broken)
    with pytest.raises(CameraFileError, match="distortion"):
        CameraModel.from_dict(dict(document, distortion=[0, 0]))


def test_mount_composition() -> None:
    mount = CameraMount((1.0, 2.0, 3.0), roll=0.1, pitch=0.2, yaw=0.3)
    expected = trans(1, 2, 3) @ rot_z(0.1) @ rot_x(0.2) @ rot_y(0.3)
    np.testing.assert_allclose(mount.transform(), expected)


def test_world_to_camera() -> None:
    pose = trans(100, 0, 0) @ rot_y(math.pi / 2)  # optical axis along world x
    np.testing.assert_allclose(world_to_camera(pose, [[1100.0, 0, 0]]), [[0, 0, 1000.0]],
                               atol=1e-9)


def test_plumb_line_and_cross_reference() -> None:
    line = Reference.plumb_line("A", 3000, 0, [300.0, 100.0, 200.0])
    assert [t.id for t in line.targets] == ["A1", "A2", "A3"]
    assert [t.position_mm[2] for t in line.targets] == [100.0, 200.0, 300.0]
    assert all(t.sigma_mm == (5.0, 5.0, 1.0) for t in line.targets)
    cross = Reference.cross("C", 0, 3000, [100.0, 200.0], horizontal_height_mm=150.0,
                            horizontal_half_span_mm=200.0, azimuth_rad=0.0)
    assert [t.id for t in cross.targets] == ["C1", "C2", "CL", "CR"]
    assert cross.target("CL").position_mm == (-200.0, 3000.0, 150.0)
    assert len(cross.vertical_targets) == 2
    with pytest.raises(KeyError, match="no target 'C9'"):
        cross.target("C9")


RIG = Path(__file__).resolve().parents[2] / "resources" / "rigs" / "rm101.json"


def test_rig_file_loads_and_round_trips(tmp_path: Path) -> None:
    rig = Rig.load(RIG)
    assert rig.camera.name == "thesis" and [r.name for r in rig.references] == ["A", "B"]
    assert len(rig.targets) == 8
    rig.save(tmp_path / "rig.json")
    assert Rig.load(tmp_path / "rig.json") == rig


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="armcal.rig/0"), "field 'format'"),
        (lambda d: d.update(camera="imax"), "unknown camera 'imax'"),
        (lambda d: d["references"][0].update(heights_mm=[1.0]), "at least two light heights"),
        (lambda d: d["references"][0].update(x_mm="far"), "references\\[0\\].x_mm"),
        (lambda d: d["references"][1].update(name="A"), "duplicate target ids"),
        (lambda d: d["mount"].update(roll_deg=float("nan")), "mount.roll_deg"),
    ],
)
def test_rig_file_errors(tmp_path: Path, change: object, message: str) -> None:
    document = json.loads(RIG.read_text())
    change(document)  # type: ignore[operator]
    path = tmp_path / "rig.json"
    path.write_text(json.dumps(document))
    with pytest.raises(RigFileError, match=message):
        Rig.load(path)
