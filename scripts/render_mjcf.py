"""Render a frame of the MJCF `rlv model` writes with MuJoCo's own renderer (docs/img/mjcf_cond1.png).

Loads the file MuJoCo alone would load, starts from its cond1 keyframe, steps stock MuJoCo to
the time asked and renders the tracking camera offscreen (EGL: no display needed).

    MUJOCO_GL=egl python scripts/render_mjcf.py [--time 0.3] [--out docs/img/mjcf_cond1.png]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
from matplotlib.image import imsave  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default=str(ROOT / "configs" / "reference.toml"))
    parser.add_argument("--time", type=float, default=0.3, help="seconds after touchdown")
    parser.add_argument("--out", default=str(ROOT / "docs" / "img" / "mjcf_cond1.png"))
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "rlv.xml"
        subprocess.run([str(Path(sys.executable).parent / "rlv"), "model", args.config, "-o", str(xml)], check=True,
                       capture_output=True)
        model = mujoco.MjModel.from_xml_path(str(xml))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "cond1"))
    while data.time < args.time:
        mujoco.mj_step(model, data)
    with mujoco.Renderer(model, 540, 960) as renderer:
        renderer.update_scene(data, camera="track")
        imsave(args.out, renderer.render())
    print(f"{args.out}: cond1 at {data.time:.3f} s, camera 'track'")


if __name__ == "__main__":
    main()
