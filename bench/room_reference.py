"""Store the training room beside models trained before ``lfp train`` wrote it (``room.npz``).

Such models learnt from one room: the nominal simulation, whose empty grid the sim renders the
same every time. This takes that background, as the robot's calibration measures it at
start-up, through the models' view and stores it as their room (``lfp_baxter.lfp.observation.room_light``), so the policy
can map another room's views into it::

    python bench/room_reference.py --models docs/results/models [--driver sim] [--method flat-field]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lfp_baxter.drivers.registry import open_driver  # noqa: E402
from lfp_baxter.lfp.observation.room_light import DEFAULT_NORMALISATION, NORMALISATIONS, RoomReference  # noqa: E402
from lfp_baxter.lfp.observation.grid_view import GridView  # noqa: E402


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, required=True, action="append", help="models folder (repeatable)")
    parser.add_argument("--driver", default="sim", help="the room the models learnt in (default: the nominal sim)")
    parser.add_argument("--method", choices=NORMALISATIONS, default=DEFAULT_NORMALISATION)
    args = parser.parse_args(argv)
    with open_driver(args.driver) as driver:
        background = driver.background()
        camera = driver.describe()["camera"]
    for models in args.models:
        sidecars = sorted(p for p in models.glob("*.json") if "architecture" in json.loads(p.read_text()))
        if not sidecars:
            raise SystemExit(f"{models}: no checkpoint sidecars (*.json) to read the view size from")
        size = json.loads(sidecars[0].read_text())["image_size"]
        view = GridView.from_camera(camera, size["height"], size["width"])
        path = RoomReference(args.method, view(background)).save(models)
        print(f"{path}: {args.method}, the {args.driver} room's background at {size['height']}x{size['width']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
