"""`pushbot perceive`: one depth frame to the object's top-down mask, image mask and pose."""

from __future__ import annotations

import argparse
from pathlib import Path

from pushbot.cli.common import Formatter, Subparsers, table_point
from pushbot_base.files import strict_json


def register(groups: Subparsers) -> None:
    perceive = groups.add_parser(
        "perceive",
        help="one RGB-D frame to every object's masks, pose and outline; one is chosen",
        formatter_class=Formatter,
        description="Depth -> point cloud -> table frame (RANSAC plane) -> workspace crop -> "
        "the objects' pixels (above the table in depth; with --color also where the colour is "
        "not the table's) -> one instance per object -> each one's 224x224 top-down mask at "
        "3 mm/px (the simulator's) and pose (x, y, θ) in the table frame. The chosen object "
        "(the only one, --pick X,Y or --largest; several and no choice is refused, listing "
        "them) goes to mask_topdown.png, mask_image.png (255 = object) and object.json; every "
        "object to objects.json (pose, size, outline) and the label images "
        "objects_topdown.png / objects_image.png (pixel = object number); with --color, "
        "overlay.png.",
        epilog="example:\n  pushbot perceive --depth frame.npy --color frame.png --K 525 525 "
        "319.5 239.5 --camera-pose camera.tf --workspace 0.24 0.62 -0.3 0.3 --pick 0.4,0.05 "
        "--out out/\n  (pieces of one object joined: --pick 0.4,0.05 --pick 0.43,0.02)",
    )
    perceive.add_argument("--depth", type=Path, required=True, help="(H, W) float metres, .npy")
    perceive.add_argument("--color", type=Path,
                          help="the colour image registered to the depth: finds thin and flat "
                          "parts depth misses; draws overlay.png")  # fmt: skip
    source = perceive.add_mutually_exclusive_group(required=True)
    source.add_argument("--intrinsics", type=Path, help="intrinsics calibration YAML")
    source.add_argument("--K", type=float, nargs=4, metavar=("FX", "FY", "CX", "CY"),
                        help="pinhole intrinsics in pixels, no distortion")  # fmt: skip
    perceive.add_argument("--camera-pose", type=Path, required=True,
                          help="T_world_camera: YAML, 4 rows of 4 numbers or a .tf")  # fmt: skip
    perceive.add_argument("--workspace", type=float, nargs=4,
                          metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                          help="table-frame box to look in, m (default: 0.6 m square under the "
                          "camera)")  # fmt: skip
    perceive.add_argument("--min-height", type=float, default=0.0025,
                          help="points this far above the table are the object's, m")  # fmt: skip
    perceive.add_argument("--previous", type=Path,
                          help="the previous frame's --out directory (continuous θ)")  # fmt: skip
    choice = perceive.add_mutually_exclusive_group()
    choice.add_argument("--pick", type=table_point, metavar="X,Y", action="append",
                        help="push the object at this table-frame point (m); given again, the "
                        "pieces at the further points are joined to it (one object that "
                        "perception saw in pieces)")  # fmt: skip
    choice.add_argument("--largest", action="store_true",
                        help="push the largest object wholly in view")  # fmt: skip
    perceive.add_argument("--out", type=Path, required=True, help="directory to write into")
    perceive.add_argument("--json", action="store_true", help="print object.json")
    perceive.set_defaults(run=_perceive)


#: How to choose among several objects, in this command's flags.
CHOOSE = "choose one (--pick X,Y in the table frame, or --largest)"


def _perceive(args: argparse.Namespace) -> int:
    from calibration.errors import SeveralObjectsError
    from pushbot.rig.perceive import perceive_files

    try:
        summary, area_m2 = perceive_files(
            args.depth, args.camera_pose, args.out, args.intrinsics, args.K, args.color,
            args.workspace, args.min_height, args.previous, args.pick, args.largest,
        )  # fmt: skip
    except SeveralObjectsError as exc:
        raise exc.advised(CHOOSE) from None
    if args.json:
        print(strict_json(summary))
    else:
        pose = summary["pose"]
        found = summary["objects_found"]
        if found > 1:
            print(f"{found} objects on the table; chose #{summary['object_number']}")
        print(f"object at x {pose['x_m']:.4f} m, y {pose['y_m']:.4f} m, θ {pose['theta_deg']:.1f}° "
              f"(table frame); area {area_m2 * 1e4:.1f} cm²; table at world z "
              f"{summary['table_height_m']:.3f} m; wrote {args.out}/")  # fmt: skip
    return 0
