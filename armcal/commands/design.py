"""`armcal design`: robot poses chosen for the smallest predicted misalignment sigmas."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from armcal.cli import CommandError, write_json
from armcal.commands.calibration import RIGS, load_setup, plan_for, predicted_document
from armcal.design import DESIGN_FORMAT, DesignOptions, comparison, design_poses, repeated_plan


def _progress(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def command_design(args: argparse.Namespace) -> int:
    if args.pictures < 1 or args.frames < 1 or args.candidates < 1:
        raise CommandError("--pictures, --frames and --candidates must be at least 1")
    setup = load_setup(args.robot, args.rig, args.camera)
    thesis = plan_for(setup)
    options = DesignOptions(pictures=args.pictures, frames=args.frames,
                            candidates=args.candidates, seed=args.seed)
    design = design_poses(setup.nominal, setup.rig, setup.camera, thesis, options, _progress)
    baseline = predicted_document(setup.nominal, setup.rig, repeated_plan(thesis, args.pictures),
                                  setup.camera)
    table = comparison(design.prediction, baseline)
    print(f"{args.pictures} pictures of {args.frames} frames, {setup.camera} camera; the thesis "
          f"pose set ({len(thesis.captures())} poses) taken in turn to the same count")
    print(f"{'misalignment':<16} {'designed':>12} {'thesis':>12} {'ratio':>7}  goal")
    for name, row in table.items():
        def text(value: float | None) -> str:
            return "not seen" if value is None else f"{value:.5f} deg"
        ratio = "" if row["ratio"] is None else f"{row['ratio']:.2f}x"
        print(f"{name:<16} {text(row['designed_deg']):>12} {text(row['thesis_deg']):>12} "
              f"{ratio:>7}  {row['goal_deg']} deg {'met' if row['meets_goal'] else 'NOT met'}")
    document: dict[str, Any] = {
        "format": DESIGN_FORMAT, "camera": setup.camera, "pictures": args.pictures,
        "frames_per_picture": args.frames, "candidates": len(design.candidates),
        "seed": args.seed, "criterion": design.criterion, "comparison": table,
        "designed": design.prediction, "thesis": baseline,
        "poses_deg": [[float(v) for v in s.joints_deg] for s in design.plan.steps
                      if s.kind == "move"],
        "plan": design.plan.to_dict(),
    }
    write_json(args.json, document)
    if args.plan_out:
        write_json(args.plan_out, design.plan.to_dict())
        print(f"plan written to {args.plan_out} (armcal predict --plan, or run it)")
    print(f"result written to {args.json}")
    return 0


def register(commands: Any) -> None:
    design = commands.add_parser(
        "design", help="choose robot poses that minimise the predicted misalignment sigmas, "
                       "compared with the thesis's pose set")
    design.add_argument("--robot", help="nominal robot model file (default: the RM-101)")
    design.add_argument("--rig", help="rig file (camera, mount, references)")
    design.add_argument("--camera", choices=sorted(RIGS), help="camera preset (and default rig)")
    design.add_argument("--pictures", type=int, required=True, help="number of pictures (poses)")
    design.add_argument("--frames", type=int, default=10, help="frames per picture (default 10)")
    design.add_argument("--candidates", type=int, default=1500,
                        help="random candidate poses to choose from (default 1500)")
    design.add_argument("--seed", type=int, default=0, help="seed of the candidate draw")
    design.add_argument("--json", required=True, metavar="OUT", help="result file")
    design.add_argument("--plan-out", metavar="PLAN.json", help="write the designed plan")
    design.set_defaults(handler=command_design)
