"""Write docs/frames.png, the picture of the intrinsic coordinate systems C1-C4.

    python tools/frame_figure.py                # writes docs/frames.png
    python tools/frame_figure.py -o frames.png  # somewhere else

The picture is :func:`rpdhmm.plotting.frame_types` for its default scene (a
cup left of a box, another start on the box's right), drawn with the
library's own frames (:func:`rpdhmm.make_frame`); docs/frames.md explains it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=REPO / "docs" / "frames.png",
                    help="where to write the PNG (default: docs/frames.png)")
    ap.add_argument("--dpi", type=int, default=90,
                    help="resolution (default 90; the PNG stays < 200 KB)")
    args = ap.parse_args(argv)

    from rpdhmm import plotting

    path = plotting.save(plotting.frame_types(), args.output, dpi=args.dpi)
    print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
