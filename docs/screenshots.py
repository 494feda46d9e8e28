"""The docs' screenshots, taken of the Rerun viewer itself, from the repository root:

    python docs/screenshots.py

It runs ``paper`` and ``faults`` with their recordings and opens each in the viewer that
rerun-sdk ships (``rerun FILE.rrd --screenshot-to PNG``) at 1280 x 800, the smallest window
the layout is made for: ``paper`` with its world tab in front (``docs/paper.png``) and with
its map tab (``docs/paper_map.png``, the layout sent beside the recording as a blueprint
file), ``faults`` with its world tab (``docs/faults.png``), and the ROS-map walkthrough, a
world imported from ``worlds/maps/rooms.yaml`` and a run across it, on its map tab with the
occupancy grid under it (``docs/imported_map.png``), and ``rooms``, AMCL in the loop, on its
map tab with the likelihood field and the particles (``docs/amcl_rooms.png``). The viewer
needs a display; on a machine without one, ``xvfb-run -a python docs/screenshots.py`` (Xvfb
and a software Vulkan driver, such as Mesa's lavapipe).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from testbed.cli.jobs import import_map_job, run_job
from testbed.outputs.recording import run_blueprint

WINDOW = "1280x800"
# the viewer's warnings (a software rasteriser, a container) would sit over the world view as
# notifications: its log kept to errors, they are not raised
QUIET_VIEWER = {**os.environ, "RUST_LOG": "error"}
SHOTS = (("paper", "world", "paper.png"), ("paper", "map", "paper_map.png"),
         ("faults", "world", "faults.png"), ("rooms_map", "map", "imported_map.png"),
         ("rooms", "map", "amcl_rooms.png"))
EXAMPLE_MAP = Path(__file__).resolve().parents[1] / "worlds" / "maps" / "rooms.yaml"
# the walkthrough of docs/guides/ros-maps.md: a world imported from the example map, a run
# across it
EXAMPLE_RUN = ('name = "rooms_map"\nworld = "rooms_map.toml"\nduration_s = 60.0\n'
               "start = [0.3, 3.6, -90.0]\ngoal = [4.5, 1.0]\n")


def viewer() -> str:
    """The ``rerun`` beside this interpreter (rerun-sdk's viewer), else the one on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    found = str(beside) if beside.exists() else shutil.which("rerun")
    if found is None:
        raise SystemExit("screenshots: no 'rerun' viewer found (pip install rerun-sdk)")
    return found


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder for the PNGs")
    args = parser.parse_args()
    rerun = viewer()
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        import_map_job(EXAMPLE_MAP, folder / "rooms_map.toml")
        (folder / "rooms_map_run.toml").write_text(EXAMPLE_RUN, encoding="utf-8")
        sources = {"rooms_map": str(folder / "rooms_map_run.toml")}
        results = {}
        for scenario in dict.fromkeys(name for name, _, _ in SHOTS):
            rrd = folder / f"{scenario}.rrd"
            results[scenario] = run_job(sources.get(scenario, scenario), record=rrd,
                                        json_path=folder / f"{scenario}.json")[0]
        for scenario, tab, png in SHOTS:
            files = [str(folder / f"{scenario}.rrd")]
            if tab != "world":  # the recording opens on its world tab: a blueprint beside it
                layout = folder / f"{scenario}-{tab}.rbl"
                run_blueprint(results[scenario], tab).save("testbed", layout)
                files.append(str(layout))
            target = args.out / png
            target.unlink(missing_ok=True)
            subprocess.run([rerun, *files, "--screenshot-to", str(target), "--window-size",
                            WINDOW], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                           timeout=300, check=False, env=QUIET_VIEWER)
            if not target.exists() or target.stat().st_size == 0:
                raise SystemExit(f"screenshots: the viewer wrote no {target} (is there a "
                                 "display? see the docstring)")
            print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
