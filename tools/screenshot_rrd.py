"""Screenshots of an .rrd without a display: rerun's headless viewer, driven over gRPC.

    VK_ICD_FILENAMES=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json WGPU_BACKEND=vulkan \\
        .venv/bin/python tools/screenshot_rrd.py FILE.rrd OUT.png [--at-s 15] [--view "base frame"]

Needs a graphics adapter: a GPU, or Mesa's software Vulkan (Debian: mesa-vulkan-drivers,
then the two variables above); with Mesa's OpenGL alone the headless viewer panics
("Failed to get render context"). --at-s moves the time cursor to that many seconds
after the recording's start; --view shoots the one view whose name starts so (default:
the whole viewer). Prints the views of the blueprint, one JSON line.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rrd", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--at-s", type=float, default=None)
    parser.add_argument("--view", default=None)
    parser.add_argument("--port", type=int, default=9877)
    parser.add_argument("--wait-s", type=float, default=5.0, help="time the viewer gets to load the file")
    args = parser.parse_args()
    from rerun.experimental import ViewerClient

    beside = Path(sys.executable).with_name("rerun")
    with ViewerClient.spawn(headless=True, port=args.port, hide_welcome_screen=True,
                            executable_path=str(beside) if beside.is_file() else None) as viewer:
        viewer.open(str(args.rrd.resolve()))
        time.sleep(args.wait_s)
        state = viewer.get_state()
        recording = state.recordings[0]
        timeline = recording.timelines[0]
        if args.at_s is not None:
            import numpy as np

            at = int(timeline.start + args.at_s * 1e9)
            viewer.set_time(timeline.name, timestamp=np.datetime64(at, "ns"))
            time.sleep(1.0)
        view = None
        if args.view is not None:
            view = next(v.view_id for v in state.views if v.name.startswith(args.view))
        viewer.save_screenshot(str(args.out.resolve()), view)
        time.sleep(1.0)
        print(json.dumps({"out": str(args.out), "timeline": timeline.name, "views": sorted(v.name for v in state.views)}))
        viewer.quit()


if __name__ == "__main__":
    main()
