"""Calibration commands: plan, calibrate (on the simulated rig), solve, render."""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from armcal.cli import CommandError, read_json, write_json
from armcal.lsq import LsqOptions, LsqSolver
from armcal.plan import Plan
from armcal.registry import create
from armcal.rig import Rig
from armcal.robot import RobotModel, axis_parameters, parse_joint_list_deg
from armcal.runner import RunEvent, Runner
from armcal.session import Session
from armcal.simulation import SimWorld, simulated_picture, synthetic_observation
from armcal.workflow import (  # re-exported: other commands and tests take them from here
    CALIBRATION_FRAMES,
    CAMERA_NOISE_PX,
    CENTROID_SIGMA_PX,
    DEFAULT_ROBOT,
    METHODS,
    RIGS,
    THESIS_FRAMES,
    TRUTH_EXAMPLE,
    Setup,
    load_setup,
    make_world,
    plan_for,
    solve_observations,
    thesis_plan_for,
)

__all__ = ["CALIBRATION_FRAMES", "CAMERA_NOISE_PX", "CENTROID_SIGMA_PX", "RIGS", "Setup",
           "load_setup", "make_world", "plan_for", "register", "thesis_plan_for"]


def command_plan(args: argparse.Namespace) -> int:
    setup = load_setup(args.robot, args.rig, args.camera)
    plan = _default_plan(setup, args)
    print(plan.summary())
    if args.json:
        write_json(args.json, plan.to_dict())
    return 0


def _progress(event: RunEvent) -> None:
    if event.kind in ("step_finished", "step_failed", "retake", "run_finished", "aborted"):
        print(f"[{event.done}/{event.total}] {event.kind} {event.step_id} {event.message}",
              file=sys.stderr)


def _default_plan(setup: Setup, args: argparse.Namespace) -> Plan:
    """The plan of `_add_plan_arguments`' options (--neighbours, --frames)."""
    if args.frames < 1:
        raise CommandError(f"--frames must be at least 1 (frames averaged per picture), not "
                           f"{args.frames}")
    return plan_for(setup, neighbours=args.neighbours, frames=args.frames)


def load_plan(path: str) -> Plan:
    """A plan file (armcal.plan/1: from `plan --json`, `design --plan-out`, `cross-plan`)."""
    return Plan.from_dict(read_json(path, "--plan"), source=path)


def driver_spec(text: str | None, default: str) -> tuple[str, str | None]:
    """'scp1:/dev/ttyACM0' -> ('scp1', '/dev/ttyACM0'); 'sim' -> ('sim', None)."""
    name, _, address = (text or default).partition(":")
    if not name:
        raise CommandError(f"a driver is DRIVER[:ADDRESS], got {text!r}; see armcal devices")
    return name, address or None


def _devices(args: argparse.Namespace, world: SimWorld | None) -> tuple[Any, Any]:
    """The robot and camera drivers: simulated ones (or real driver code over the simulated
    controller) with --sim, else the named drivers at their addresses."""
    robot_name, robot_address = driver_spec(args.robot_driver, "sim")
    camera_name, camera_address = driver_spec(args.camera_driver, "sim")
    devices = []
    for kind, name, address in (("robot", robot_name, robot_address),
                                ("camera", camera_name, camera_address)):
        options: dict[str, Any] = {}
        if address is not None:
            options["address"] = address
        if world is not None and address is None:
            options["world"] = world
        elif name == "sim":
            raise CommandError(f"the sim {kind} driver drives the simulated rig: add --sim")
        devices.append(create(kind, name, **options))  # type: ignore[arg-type]
    return devices[0], devices[1]


def command_calibrate(args: argparse.Namespace) -> int:
    folder = Path(args.session or f"armcal-session-{datetime.now(UTC):%Y%m%d-%H%M%S}")
    truth: RobotModel | None = None
    if args.resume:
        session = Session.open(folder)
        options = session.options
        setup = Setup(session.robot, session.rig, str(options.get("camera", "thesis")))
        if "truth" in options:
            truth = RobotModel.from_dict(options["truth"], source=f"{folder} (truth)")
        plan = session.plan
        args.robot_driver = args.robot_driver or options.get("robot_driver")
        args.camera_driver = args.camera_driver or options.get("camera_driver")
    else:
        setup = load_setup(args.robot, args.rig, args.camera)
        if args.sim:
            if args.truth is None:
                raise CommandError("--sim needs --truth TRUTH.json: the geometry the simulated "
                                   "arm really has")
            truth = RobotModel.load(args.truth)
            if truth.dof != setup.nominal.dof:
                raise CommandError(f"the truth file has {truth.dof} joints, the nominal model "
                                   f"{setup.nominal.dof}")
        elif not (args.robot_driver and args.camera_driver):
            raise CommandError("name the devices with --robot-driver DRIVER[:ADDRESS] and "
                               "--camera-driver DRIVER[:ADDRESS] (see armcal devices), or use "
                               "--sim for the simulated rig")
        plan = load_plan(args.plan) if args.plan else _default_plan(setup, args)
        options = {"camera": setup.camera, "seed": args.seed, "method": args.method,
                   "backlash_deg": args.backlash_deg, "steps_per_deg": args.steps_per_deg,
                   "robot_driver": args.robot_driver or "sim",
                   "camera_driver": args.camera_driver or "sim"}
        if truth is not None:
            options.update(truth=truth.to_dict(), truth_file=str(args.truth))
        session = Session.create(folder, robot=setup.nominal, rig=setup.rig, plan=plan,
                                 options=options)
    world = (make_world(truth, setup.rig, int(options.get("seed", 0)), options)
             if truth is not None else None)
    robot, camera = _devices(args, world)
    runner = Runner(plan, robot, camera, session, nominal=setup.nominal, rig=setup.rig,
                    on_event=_progress)
    try:
        outcome = runner.run()
    finally:
        robot.close()
        camera.close()
    if not outcome.ok:
        print(f"armcal calibrate: the run stopped: {outcome.reason} (session kept in {folder}; "
              "continue it with --resume)", file=sys.stderr)
        return 1
    return _solve_and_write(session, outcome.observations, args.json, args.method)


def _solve_and_write(session: Session, observations: dict[str, Any], json_path: str,
                     method: str = "thesis") -> int:
    outcome = solve_observations(session.robot, session.rig, session.plan, observations, method)
    document, ok, reason, seconds = outcome.document, outcome.ok, outcome.reason, outcome.seconds
    document["session"] = str(session.folder)
    write_json(json_path, document)
    if not ok:
        print(f"armcal: the solver failed: {reason}", file=sys.stderr)
        return 1
    sigmas = document.get("misalignment_sigma", {})
    for axis, values in document["misalignments"].items():
        words = []
        for kind in ("twist", "skew"):
            value = values[kind]
            sigma = sigmas.get(axis, {}).get(kind) if isinstance(sigmas, dict) else None
            text = "not observable" if value is None else f"{value:+.4f} deg"
            if sigma is not None:
                text += f" +- {sigma:.4f}"
            words.append(f"{kind} {text}")
        print(f"{axis:<9} " + "   ".join(words))
    print(f"solved in {seconds * 1e3:.0f} ms; result written to {json_path}")
    return 0


def command_solve(args: argparse.Namespace) -> int:
    session = Session.open(args.session)
    observations = session.observations()
    missing = [s.id for s in session.plan.captures() if s.id not in observations]
    if missing:
        raise CommandError(f"session {args.session} lacks {len(missing)} picture(s), first "
                           f"{missing[0]}; finish it with calibrate --resume")
    return _solve_and_write(session, observations, args.json, args.method)


def predicted_document(nominal: RobotModel, rig: Rig, plan: Plan, camera: str) -> dict[str, Any]:
    """The Cramer-Rao prediction of the least-squares sigmas for a plan before it runs: the
    pictures the nominal arm would take, the camera's centroid noise, the plan's frames."""
    world = SimWorld(nominal, rig, seed=None)
    observations = {}
    for step in plan.captures():
        joints = np.radians(plan.step(step.depends_on[0]).joints_deg)
        observations[step.id] = synthetic_observation(world, step.id, joints, step.targets,
                                                      (0.0, 0.0), step.frames)
    noise = CAMERA_NOISE_PX.get(camera, CAMERA_NOISE_PX["thesis"])
    frames = max(step.frames for step in plan.captures())
    solver = LsqSolver(nominal, rig, observations, LsqOptions(pixel_sigma_px=noise,
                                                              frames=frames))
    identifiable, covariance, unobservable = solver.predicted_covariance()
    names = solver.problem.names
    sigma = np.full(len(names), np.nan)
    sigma[identifiable] = np.sqrt(np.clip(np.diag(covariance), 0, None))
    by_name = dict(zip(names, sigma, strict=True))
    seen = dict(zip(names, identifiable, strict=True))
    table: dict[str, dict[str, float | None]] = {}
    for axis, pair in axis_parameters(nominal).items():
        table[axis] = {kind: (math.degrees(by_name[name]) if seen.get(name) else None)
                       for kind, name in zip(("twist", "skew"), pair, strict=True)}
    return {
        "format": "armcal.prediction/1", "camera": camera, "pictures": len(observations),
        "frames_per_picture": frames, "centroid_sigma_px": list(noise),
        "misalignment_sigma_deg": table,
        "parameters": [{"name": n, "sigma": (float(s) if seen[n] else None),
                        "identifiable": bool(seen[n])} for n, s in zip(names, sigma, strict=True)],
        "unobservable": [u.description for u in unobservable],
    }


def command_predict(args: argparse.Namespace) -> int:
    setup = load_setup(args.robot, args.rig, args.camera)
    plan = load_plan(args.plan) if args.plan else _default_plan(setup, args)
    document = predicted_document(setup.nominal, setup.rig, plan, setup.camera)
    for axis, kinds in document["misalignment_sigma_deg"].items():
        text = "   ".join(f"{kind} " + ("not observable" if value is None else f"{value:.4f} deg")
                           for kind, value in kinds.items())
        print(f"predicted sigma {axis:<9} {text}")
    for line in document["unobservable"]:
        print(f"not observable: {line}")
    write_json(args.json, document)
    return 0


def command_render(args: argparse.Namespace) -> int:
    setup = load_setup(None, args.rig, args.camera)
    truth = RobotModel.load(args.truth)
    joints = parse_joint_list_deg(args.joints, truth)
    world = SimWorld(truth, setup.rig, seed=args.seed)
    world.command(joints)
    picture = simulated_picture(world, noise=not args.no_noise)
    if picture.dtype != np.uint8:
        picture = np.clip(np.rint(picture), 0, 255).astype(np.uint8)
    if not cv2.imwrite(str(args.out), picture):
        raise CommandError(f"cannot write {args.out}; use a .png path in a folder that exists")
    seen = [light for light in world.project_lights() if light.in_view]
    print(f"wrote {args.out}: {setup.camera} camera, {len(seen)} light(s) in view: "
          + ", ".join(f"{light.target_id} ({light.x_px:.2f}, {light.y_px:.2f})" for light in seen))
    return 0


def command_demo(args: argparse.Namespace) -> int:
    """The headless simulated calibration (make run without a display): an arm
    with known misalignments, then the recovered against the true values."""
    nominal = RobotModel.load(DEFAULT_ROBOT)
    truth = RobotModel.load(TRUTH_EXAMPLE)
    print(f"nominal robot {DEFAULT_ROBOT.name}: {nominal.name}; simulated true arm "
          f"{TRUTH_EXAMPLE.name}; camera {args.camera}")
    folder = Path(args.session or tempfile.mkdtemp(prefix="armcal-demo-"))
    result_file = folder.parent / f"{folder.name}-result.json"
    code = command_calibrate(argparse.Namespace(
        sim=True, truth=str(TRUTH_EXAMPLE), robot=None, rig=None, camera=args.camera,
        method="thesis", seed=0, backlash_deg=0.0, steps_per_deg=None, session=str(folder),
        robot_driver=None, camera_driver=None, plan=None, neighbours=True,
        frames=CALIBRATION_FRAMES,
        resume=False, json=str(result_file)))
    if code != 0:
        return code
    document = json.loads(result_file.read_text(encoding="utf-8"))
    print("axis      kind   true (deg)  measured (deg)  error (deg)")
    for axis, (twist_name, skew_name) in axis_parameters(nominal).items():
        if axis not in document["misalignments"]:
            continue
        for kind, name in (("twist", twist_name), ("skew", skew_name)):
            true = math.degrees(truth.parameter(name) - nominal.parameter(name))
            measured = document["misalignments"][axis][kind]
            if measured is None:
                print(f"{axis:<9} {kind:<6} {true:+10.4f}  not observable ({axis} {kind})")
                continue
            print(f"{axis:<9} {kind:<6} {true:+10.4f}  {measured:+14.4f}  {measured - true:+11.4f}")
    print(f"session in {folder}, result in {result_file}")
    return 0


def register(commands: Any) -> None:
    demo = commands.add_parser("demo", help="a simulated calibration with known answers "
                                            "(make run)")
    demo.add_argument("--camera", choices=sorted(RIGS), default="thesis", help="camera preset")
    demo.add_argument("--session", help="session folder (default: a new temporary one)")
    demo.set_defaults(handler=command_demo)

    plan = commands.add_parser("plan", help="print the calibration sequence without moving")
    plan.add_argument("--robot", help="nominal robot model file (default: the RM-101)")
    plan.add_argument("--rig", help="rig file (camera, mount, references)")
    plan.add_argument("--camera", choices=sorted(RIGS), help="camera preset (and default rig)")
    plan.add_argument("--json", metavar="OUT", help="write the plan as JSON")
    _add_plan_arguments(plan)
    plan.set_defaults(handler=command_plan)

    calibrate = commands.add_parser("calibrate", help="run a calibration and solve it")
    calibrate.add_argument("--sim", action="store_true",
                           help="the simulated rig (both drivers simulated unless named)")
    calibrate.add_argument("--robot-driver", metavar="DRIVER[:ADDRESS]",
                           help="robot driver, e.g. scp1:/dev/ttyACM0; with --sim and no "
                                "address the driver runs over the simulated controller")
    calibrate.add_argument("--camera-driver", metavar="DRIVER[:ADDRESS]", help="camera driver")
    calibrate.add_argument("--truth", help="robot model file of the simulated arm's true "
                                           "geometry")
    calibrate.add_argument("--robot", help="nominal robot model file (default: the RM-101)")
    calibrate.add_argument("--rig", help="rig file")
    calibrate.add_argument("--camera", choices=sorted(RIGS), help="camera preset")
    calibrate.add_argument("--plan", help="plan file to run (default: the thesis plan for the "
                                          "robot and rig, with neighbours unless "
                                          "--no-neighbours; a designed or cross plan also)")
    _add_plan_arguments(calibrate)
    calibrate.add_argument("--method", default="thesis", choices=list(METHODS),
                           help="solver: thesis (the thesis's equations) or lsq (least squares "
                                "over every picture, with sigmas)")
    calibrate.add_argument("--seed", type=int, default=0, help="simulation seed")
    calibrate.add_argument("--backlash-deg", type=float, default=0.0,
                           help="simulated gear backlash per joint, deg")
    calibrate.add_argument("--steps-per-deg", type=float, default=None,
                           help="simulated stepper resolution, steps per deg")
    calibrate.add_argument("--session", help="session folder (default: a new dated folder)")
    calibrate.add_argument("--resume", action="store_true",
                           help="continue the session from its next unfinished picture")
    calibrate.add_argument("--json", required=True, metavar="RESULT",
                           help="result file (armcal.result/1)")
    calibrate.set_defaults(handler=command_calibrate)

    solve = commands.add_parser("solve", help="solve a recorded session again")
    solve.add_argument("session", help="session folder")
    solve.add_argument("--method", default="thesis", help="solver (default: thesis)")
    solve.add_argument("--json", required=True, metavar="RESULT", help="result file")
    solve.set_defaults(handler=command_solve)

    predict = commands.add_parser("predict", help="predicted sigmas of a plan before it runs")
    predict.add_argument("--plan", help="plan file (default: the plan for --robot and --rig)")
    predict.add_argument("--robot", help="nominal robot model file (default: the RM-101)")
    predict.add_argument("--rig", help="rig file")
    predict.add_argument("--camera", choices=sorted(RIGS), help="camera preset")
    predict.add_argument("--json", required=True, metavar="OUT", help="prediction file")
    _add_plan_arguments(predict)
    predict.set_defaults(handler=command_predict)

    render = commands.add_parser("render", help="one simulated picture of the true arm")
    render.add_argument("--truth", required=True, help="robot model file of the true arm")
    render.add_argument("--joints", required=True, help="joint angles, deg, e.g. 0,0,0,0,0")
    render.add_argument("--camera", choices=sorted(RIGS), default=None, help="camera preset")
    render.add_argument("--rig", help="rig file")
    render.add_argument("--seed", type=int, default=0, help="noise seed")
    render.add_argument("--no-noise", action="store_true", help="the noise-free picture")
    render.add_argument("--out", required=True, help="PNG file to write")
    render.set_defaults(handler=command_render)


def _add_plan_arguments(parser: argparse.ArgumentParser) -> None:
    """The default plan's options (ignored with --plan FILE)."""
    parser.add_argument("--neighbours", action=argparse.BooleanOptionalAction, default=True,
                        help="beyond the thesis (the default): the horizontal axes' pictures "
                             "also record the other lights of the line in view where the plan "
                             "predicts that lowers the errors (the thesis camera: about 25 %% "
                             "lower shoulder and elbow twist errors); --no-neighbours: the "
                             "thesis's own pictures, one light each")
    parser.add_argument("--frames", type=int, default=CALIBRATION_FRAMES,
                        help=f"frames averaged per picture (default {CALIBRATION_FRAMES}; the "
                             f"thesis averaged {THESIS_FRAMES}, with which the thesis "
                             "camera's errors are about 1.5x larger)")
