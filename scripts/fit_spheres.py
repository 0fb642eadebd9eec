"""Fit the GIRONA 500 safety spheres (Simoni et al., Fig. 1) to the URDF collision geometry.

Usage::

    python scripts/fit_spheres.py            # print the sphere sets as Python constants
    python scripts/fit_spheres.py --write    # also replace the block in src/tpqp/spheres.py

The method lives in :mod:`tpqp.sphere_fitting` (``tpqp spheres fit`` runs it on any URDF);
this script fits ``urdf/girona500_arm.urdf`` with the plans 2+1 and 9+2, the jaw exempt in
mode 2, and renders the bundled block of ``src/tpqp/spheres.py``.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from tpqp.resources import girona500_urdf
from tpqp.sphere_fitting import SphereFit, fit_spheres
from tpqp.spheres import GIRONA500_JAW_FRAME

SPHERES_FILE = Path(__file__).resolve().parents[1] / "src" / "tpqp" / "spheres.py"


def render(fit: SphereFit) -> str:
    """The Python block for src/tpqp/spheres.py."""
    lines = ["GIRONA500_SPHERES: dict[int, tuple[SafetySphere, ...]] = {"]
    for mode, mode_fit in fit.modes.items():
        lines.append(f"    {mode}: (")
        for s in mode_fit.spheres:
            offset = ", ".join(f"{v + 0.0:.3f}" if abs(v) >= 5e-4 else "0.000" for v in s.offset)
            lines.append(
                f'        SafetySphere("{s.name}", "{s.frame}", ({offset}), {s.radius:.3f}),'
            )
        lines.append("    ),")
    lines.append("}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--write", action="store_true", help="update src/tpqp/spheres.py")
    args = parser.parse_args()
    fit = fit_spheres(girona500_urdf(), exempt=[GIRONA500_JAW_FRAME], log=True)
    print(fit.summary())
    block = render(fit)
    print(block)
    if args.write:
        text = SPHERES_FILE.read_text()
        pattern = re.compile(r"(# BEGIN FITTED SPHERES\n).*?(\n# END FITTED SPHERES)", re.S)
        SPHERES_FILE.write_text(pattern.sub(lambda m: m.group(1) + block + m.group(2), text))
        print(f"wrote {SPHERES_FILE}")


if __name__ == "__main__":
    main()
