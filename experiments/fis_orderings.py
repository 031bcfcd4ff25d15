"""Check the orderings Table 3.1 encodes on a dense input grid, and how far the Mamdani centroid
departs from monotonicity between the prototypes.

    .venv/bin/python experiments/fis_orderings.py

Grid: gender 0..1 (101), distance 0..10 m (201), relationship 0..1 (101), float64.
"""

from __future__ import annotations

import torch

import torchprox as tp


def main() -> None:
    g = torch.linspace(0, 1, 101, dtype=torch.float64)
    d = torch.linspace(0, 10, 201, dtype=torch.float64)
    r = torch.linspace(0, 1, 101, dtype=torch.float64)
    for preset in ("thesis-initial", "thesis-truth"):
        fis = tp.SocialFIS.from_preset(preset, dtype=torch.float64)
        with torch.no_grad():
            out = fis(g[:, None, None], d[None, :, None], r[None, None, :])  # (gender, distance, relationship)
            fam, _, stranger = (float(mf.mean) for mf in fis.inputs["relationship"].values())
            gap_rel = fis(g[:, None], d[None, :], stranger) - fis(g[:, None], d[None, :], fam)
        near, far = out[:, d < 2.7, :], out[:, d > 3.3, :]
        print(f"{preset}:")
        print(f"  stranger - familiar (at the set centres), min over gender x distance: {gap_rel.min():.4f} m")
        print(f"  female - male, min over distance x relationship: {(out[-1] - out[0]).min():.4f} m")
        print(f"  min Far value - max Near value (d < 2.7 m vs d > 3.3 m): {(far.amin(1) - near.amax(1)).min():.4f} m")
        steps = {"relationship": out.diff(dim=2), "gender": out.diff(dim=0), "distance": out.diff(dim=1)}
        print("  largest decrease between neighbouring grid inputs (non-monotonicity): "
              + ", ".join(f"{k} {-v.min():.4f} m" for k, v in steps.items()))


if __name__ == "__main__":
    main()
