"""Write assets/urdf/<robot>.urdf from conf/robot/<robot>.yaml (the committed files must equal this).

Usage: python scripts/make_urdf.py [--check] [robot ...]
"""

from __future__ import annotations

import argparse
import sys

from ur10rl.kinematics.model import ROBOT_NAMES, load_robot_model
from ur10rl.kinematics.urdf import make_urdf


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("robots", nargs="*", default=list(ROBOT_NAMES))
    parser.add_argument("--check", action="store_true", help="fail if a committed URDF differs")
    args = parser.parse_args(argv)
    stale = []
    for name in args.robots:
        model = load_robot_model(name)
        text = make_urdf(model)
        if args.check:
            if not model.urdf.exists() or model.urdf.read_text() != text:
                stale.append(str(model.urdf))
        else:
            model.urdf.parent.mkdir(parents=True, exist_ok=True)
            model.urdf.write_text(text)
            print(f"wrote {model.urdf}")
    if stale:
        print("out of date (run scripts/make_urdf.py): " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
