"""Write the forward-kinematics fixture the KDL cross-check compares against.

Each row holds a PA-10 joint configuration and the pose of ``tool0`` computed
by Pinocchio from ``python/rpdhmm/robots/pa10.urdf``: position (x, y, z) [m]
and the rotation matrix, row-major (r00 .. r22). The configurations are the
zero posture, the rest posture, single-joint moves to each limit and seeded
random in-limit configurations.

    python tests/kdl/make_fixture.py [--urdf PATH] [--out PATH] [--count N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pinocchio as pin

HERE = Path(__file__).resolve().parent
URDF = HERE.parents[1] / "python" / "rpdhmm" / "robots" / "pa10.urdf"
OUT = HERE / "pa10_fk_fixture.csv"
SEED = 7


def configurations(model, count: int, seed: int) -> np.ndarray:
    lo, hi = np.asarray(model.lowerPositionLimit), np.asarray(model.upperPositionLimit)
    rows = [np.zeros(model.nq), np.array([0.0, np.pi / 4, 0.0, np.pi / 2, 0.0, np.pi / 4, 0.0])]
    for j in range(model.nq):
        for bound in (lo, hi):
            q = np.zeros(model.nq)
            q[j] = bound[j]
            rows.append(q)
    rng = np.random.default_rng(seed)
    while len(rows) < count:
        rows.append(rng.uniform(lo, hi))
    return np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--urdf", type=Path, default=URDF)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--count", type=int, default=100)
    ap.add_argument("--seed", type=int, default=SEED)
    args = ap.parse_args()

    model = pin.buildModelFromUrdf(str(args.urdf))
    data = model.createData()
    fid = model.getFrameId("tool0")
    names = [model.names[j] for j in range(1, model.njoints)]
    header = names + ["x", "y", "z"] + [f"r{i}{j}" for i in range(3) for j in range(3)]
    lines = [
        "# tool0 poses of the PA-10 URDF computed by Pinocchio "
        f"{pin.__version__}; regenerate with tests/kdl/make_fixture.py",
        ",".join(header),
    ]
    for q in configurations(model, args.count, args.seed):
        pin.framesForwardKinematics(model, data, q)
        pose = data.oMf[fid]
        values = list(q) + list(pose.translation) + list(pose.rotation.reshape(-1))
        lines.append(",".join(f"{v:.17g}" for v in values))
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.count} poses to {args.out}")


if __name__ == "__main__":
    main()
