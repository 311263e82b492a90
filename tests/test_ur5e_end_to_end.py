"""End to end on the UR5e, as a user with one would go: a rig suggested for it, a simulated
calibration (rendered pictures, the detector, the runner, least squares), the calibrated model
exported as URDF and as UR calibration file, both read back, and a UR script corrected."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yourdfpy

from armcal.cli import main
from armcal.model.kinematics import forward_batch
from armcal.model.robot import RobotModel
from armcal.model.robot_import import ur_segments
from armcal.sim.studies import random_truth, true_misalignments_deg

ROOT = Path(__file__).resolve().parents[1]
UR5E = ROOT / "resources" / "robots" / "ur5e.json"
RIG = ROOT / "resources" / "rigs" / "ur5e-hd.json"


@pytest.mark.slow
def test_ur5e_calibrate_export_and_filter(tmp_path: Path) -> None:
    nominal = RobotModel.load(UR5E)
    truth = random_truth(nominal, np.random.default_rng(21))
    truth.save(tmp_path / "truth.json")
    result = tmp_path / "result.json"
    assert main(["calibrate", "--sim", "--truth", str(tmp_path / "truth.json"), "--robot",
                 str(UR5E), "--rig", str(RIG), "--camera", "hd", "--seed", "4",
                 "--session", str(tmp_path / "session"), "--json", str(result)]) == 0
    document = json.loads(result.read_text(encoding="utf-8"))
    assert document["ok"] and document["method"] == "lsq"
    assert list(document["misalignments"]) == list(nominal.joint_names)
    true = true_misalignments_deg(truth, nominal)
    for axis, kinds in document["misalignments"].items():
        for kind, value in kinds.items():
            if value is None:
                assert f"{axis}.{kind}" in document["unobservable"]
                continue
            sigma = document["misalignment_sigma"][axis][kind]
            assert abs(value - true[axis][kind]) < max(0.01, 4 * sigma), (axis, kind)

    calibrated = tmp_path / "calibrated.json"
    for form, out in (("robot", calibrated), ("urdf", tmp_path / "calibrated.urdf"),
                      ("ur-yaml", tmp_path / "calibration.yaml")):
        assert main(["export", str(result), "--robot", str(UR5E), "--format", form,
                     "--out", str(out)]) == 0
    model = RobotModel.load(calibrated)
    joints = np.random.default_rng(5).uniform(-math.pi, math.pi, (200, 6))
    poses = forward_batch(model, joints)

    # The URDF, as yourdfpy reads it, has the calibrated model's tool pose.
    urdf = yourdfpy.URDF.load(str(tmp_path / "calibrated.urdf"), load_meshes=False,
                              load_collision_meshes=False)
    order = [urdf.actuated_joint_names.index(name) for name in nominal.joint_names]
    for vector, pose in zip(joints[:50], poses[:50], strict=True):
        configuration = np.zeros(6)
        configuration[order] = vector
        urdf.update_cfg(configuration)
        expected = np.array(urdf.get_transform("tool0", urdf.base_link))
        assert np.allclose(expected[:3, 3] * 1000.0, pose[:3, 3], atol=1e-6)

    # The UR calibration file, imported again, is the same arm up to wrist_3's frame; what
    # lies beyond it (UR keeps the flange fixed to wrist_3) is the file's comment.
    assert main(["robot", "import", str(tmp_path / "calibration.yaml"),
                 "--out", str(tmp_path / "back.json")]) == 0
    back = RobotModel.load(tmp_path / "back.json")
    _, flange = ur_segments(model)
    written = (tmp_path / "calibration.yaml").read_text(encoding="utf-8")
    assert ("tool after wrist_3" in written) == (not np.allclose(flange, np.eye(4), atol=1e-12))
    assert np.abs(forward_batch(back, joints) @ flange - poses).max() < 1e-6

    # A UR script: each movej gets the joints the calibrated arm needs for the nominal pose.
    program = tmp_path / "job.script"
    targets = [[0.1, -1.2, 1.0, -1.4, -1.57, 0.3], [1.0, -0.8, 0.6, -1.0, -1.2, -0.5]]
    program.write_text("def job():\n" + "".join(
        f"  movej([{', '.join(f'{v:.6f}' for v in q)}], a=1.2, v=0.25)\n" for q in targets)
        + "end\n", encoding="utf-8")
    out = tmp_path / "job-calibrated.script"
    summary = tmp_path / "filter.json"
    assert main(["filter-program", "--nominal", str(UR5E), "--calibrated", str(calibrated),
                 "--in", str(program), "--out", str(out), "--json", str(summary)]) == 0
    lines = [line for line in out.read_text(encoding="utf-8").splitlines() if "movej" in line]
    assert len(lines) == 2
    for line, q in zip(lines, targets, strict=True):
        corrected = np.array([float(v) for v in line.split("[")[1].split("]")[0].split(",")])
        assert 0 < np.max(np.abs(corrected - q)) < math.radians(5)
        nominal_pose = forward_batch(nominal, np.array([q]))[0]
        reached = forward_batch(model, corrected[None, :])[0]
        assert np.linalg.norm(reached[:3, 3] - nominal_pose[:3, 3]) < 0.01
