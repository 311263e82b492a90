"""Every fault at every kind of step ends the same safe way: the run stops with a reason, a
stop is attempted, every picture taken so far stays in the session, and the session resumes
to a complete calibration on a healthy controller.

The robot is the real SCP/1 driver over the simulated controller; the camera the simulated one.
A fault is armed when the third picture's step starts (it strikes during that step's move) or
at that picture's first frame (it strikes while the picture is being taken)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from armcal.acquisition.device_interfaces import Frame
from armcal.acquisition.runner import RunEvent, Runner
from armcal.acquisition.session import Session
from armcal.model.presets import TRUTH_EXAMPLE, camera_preset
from armcal.model.robot import RobotModel
from armcal.procedure.plan import PlanOptions
from armcal.procedure.thesis_plan import make_plan
from armcal.service import load_setup
from armcal.sim.simulation import SimWorld
from devices.scp1.driver import Scp1Robot
from devices.scp1.firmware import opened
from devices.sim.camera import SimCamera

FAULTS = {
    # fault: (how to arm it on the controller / camera, words the reason must contain)
    "timeout": ("silent_after_moves", "no reply"),
    "garbled reply": ("garble_next_reply", "garbled reply"),
    "error reply": ("error_next_move", "error:2"),
    "alarm": ("alarm_during_move", "ALARM:2"),
    "disconnect": ("disconnect_after_moves", "connection"),
    "camera gone": ("camera", "no picture from the camera"),
}
ARMED_AT_PICTURE = 3


class _ArmingCamera(SimCamera):
    """Arms the fault at the first frame of the chosen picture."""

    def __init__(self, world: SimWorld, arm: Any) -> None:
        super().__init__(world)
        self.arm = arm

    def grab(self, timeout_s: float = 2.0) -> Frame:
        self.arm("grab")
        return super().grab(timeout_s)


def _arm(world: SimWorld, robot: Scp1Robot, fault: str) -> None:
    firmware = opened(f"world-{id(world):x}")
    switch = FAULTS[fault][0]
    values: dict[str, Any] = {"silent_after_moves": firmware.moves + 1,
                              "garble_next_reply": True, "error_next_move": 2,
                              "alarm_during_move": 2,
                              "disconnect_after_moves": firmware.moves + 1}
    if switch == "camera":
        world.faults.drop_frames = 1000
    else:
        setattr(firmware.faults, switch, values[switch])


@pytest.mark.slow
@pytest.mark.parametrize("when", ["move", "capture"])
@pytest.mark.parametrize("fault", list(FAULTS))
def test_fault_stops_safely_and_the_session_resumes(tmp_path: Path, fault: str,
                                                    when: str) -> None:
    setup = load_setup(None, camera_preset("thesis").rig_file, None)
    plan = make_plan(setup.nominal, setup.rig, PlanOptions.thesis(frames_per_picture=2))
    truth = RobotModel.load(TRUTH_EXAMPLE)
    world = SimWorld(truth, setup.rig, seed=1)
    log = tmp_path / "traffic.log"
    robot = Scp1Robot(world=world, exchange_timeout_s=0.5, traffic_log=log)
    captures = [s.id for s in plan.captures()]
    target = captures[ARMED_AT_PICTURE - 1]
    state = {"step": "", "armed": False}

    def arm(moment: str) -> None:
        if state["armed"] or state["step"] != target:
            return
        if (when == "move" and moment == "step_started") or (when == "capture"
                                                               and moment == "grab"):
            state["armed"] = True
            _arm(world, robot, fault)

    def on_event(event: RunEvent) -> None:
        if event.kind == "step_started":
            state["step"] = event.step_id
            arm("step_started")

    camera = _ArmingCamera(world, arm)
    session = Session.create(tmp_path / "session", robot=setup.nominal, rig=setup.rig, plan=plan,
                             options={})
    outcome = Runner(plan, robot, camera, session, nominal=setup.nominal, rig=setup.rig,
                     on_event=on_event, move_timeout_s=5.0, grab_timeout_s=0.5).run()
    robot.close()
    assert state["armed"]
    assert not outcome.ok
    assert FAULTS[fault][1] in outcome.reason, outcome.reason
    # A stop was attempted: sent to the controller, or its failure recorded in the session.
    traffic = log.read_text(encoding="utf-8")
    tail = traffic[traffic.rfind("> MA"):]
    stop_failed = any(e.get("kind") == "stop_failed" for e in session.events())
    assert "> S" in tail or stop_failed
    # No picture lost: all finished ones are in the session, and it says where it stopped.
    kept = Session.open(tmp_path / "session")
    assert set(kept.observations()) == set(outcome.observations)
    assert len(outcome.observations) >= ARMED_AT_PICTURE - 1
    assert kept.status == "failed"
    # Resumed on a healthy controller and camera, the run completes without retaking.
    healthy = SimWorld(truth, setup.rig, seed=1)
    resumed = Runner(plan, Scp1Robot(world=healthy), SimCamera(healthy), kept,
                     nominal=setup.nominal, rig=setup.rig).run()
    assert resumed.ok, resumed.reason
    assert set(resumed.observations) == set(captures)
    for step_id, observation in outcome.observations.items():
        assert resumed.observations[step_id].timestamp_s == observation.timestamp_s
