#!/usr/bin/env python3
"""Fits the collision capsules of tools/robot/make_dual_panda_urdf.py to the Panda collision
meshes robosuite 1.5.2 simulates (Franka's convex collision STLs, in the same link frames as
the modified-DH kinematics), and checks a capsule table against them.

MuJoCo collides the convex hull of each mesh, so that hull is what is covered: each link gets
one or two capsules, fitted to minimise their volume on points sampled every 10 mm on the
hull's surface, then grown until they contain samples every SPACING_M plus GROW_M (more
than the distance from any point of a face to its nearest sample). The hand capsule covers the hand body; the
"fingers" capsules, two per finger, cover a finger and its pad over the finger's whole travel
(in the hand frame, as robosuite's panda_gripper.xml places them). dgvd checks the fingers
against the arm itself, its mount and the other arm, not against objects: they are the part
meant to touch what is grasped and the surface it rests on.

    .venv/bin/python tools/robot/fit_capsules.py          # prints a CAPSULES table
    .venv/bin/python tools/robot/fit_capsules.py --check  # exit 1 if a vertex is outside

Needs the Python environment (tools/setup-python.sh) for robosuite's meshes and scipy.
"""
import argparse
import pathlib
import struct
import sys

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import make_dual_panda_urdf as urdf  # noqa: E402

# Links whose mesh one capsule covers badly (an elbow or a motor housing sideways).
TWO_CAPSULES = ("link1", "link2", "link3", "link4", "link5", "link6")
# Distance between the points sampled on a hull's surface for the final radii and the check
# (m); every capsule is grown by GROW_M beyond them (a face point is < 0.6 × spacing from a
# sample).
SPACING_M = 0.002
GROW_M = 0.0015
FIT_SPACING_M = 0.01
# Covered if no sampled point is further than this outside (m).
TOLERANCE_M = 1e-4


def mesh_dir():
    import robosuite

    return pathlib.Path(robosuite.__file__).parent / "models" / "assets"


def read_stl(path):
    """Vertices (n, 3) of a binary or ASCII STL."""
    data = path.read_bytes()
    if data[:5] == b"solid" and b"facet" in data[:512]:
        rows = [line.split()[1:4] for line in data.decode().splitlines() if line.strip().startswith("vertex")]
        return np.array(rows, dtype=float)
    n = struct.unpack("<I", data[80:84])[0]
    facets = np.frombuffer(data[84 : 84 + 50 * n], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    return np.unique(facets["v"].reshape(-1, 3).astype(float), axis=0)


# robosuite's panda_gripper.xml: both finger bodies sit FINGER_Z_M along the hand's z and slide
# along its y, finger 1 over [0, FINGER_TRAVEL_M], finger 2 over [-FINGER_TRAVEL_M, 0] with its
# mesh turned 180° about z; each carries a pad box (centre in the finger frame, half extents),
# mirrored for finger 2.
FINGER_Z_M = 0.0524
FINGER_TRAVEL_M = 0.04
FINGER_PAD = ((0.0, 0.0035, 0.041), (0.008, 0.004, 0.008))


def box_surface(centre, half, spacing_m):
    """Points on a box's surface at most `spacing_m` apart."""
    n = [max(int(np.ceil(2 * h / spacing_m)), 1) for h in half]
    axes = [np.linspace(-h, h, k + 1) for h, k in zip(half, n)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    on_face = (np.abs(np.abs(grid) - np.asarray(half)) < 1e-12).any(axis=1)
    return grid[on_face] + np.asarray(centre)


def finger_vertices(spacing_m):
    """Points covering both fingers (hull of the finger mesh and the pad) over their travel,
    in the hand frame: finger 1 (y > 0) first, then finger 2 (mirrored)."""
    finger = np.concatenate([hull_samples(read_stl(mesh_dir() / "grippers" / "meshes" / "panda_gripper" / "finger.stl"),
                                          spacing_m), box_surface(*FINGER_PAD, spacing_m)])
    steps = np.linspace(0.0, FINGER_TRAVEL_M, int(np.ceil(FINGER_TRAVEL_M / spacing_m)) + 1)
    one = np.concatenate([finger + [0.0, q, FINGER_Z_M] for q in steps])
    return np.concatenate([one, one * [-1.0, -1.0, 1.0]])


def link_vertices(name, spacing_m=SPACING_M):
    """Points on the convex hull of `name`'s collision mesh, in its URDF link frame: the
    hull's vertices and samples on its faces at most SPACING_M apart ("fingers": both fingers
    over their travel, in the hand frame)."""
    assets = mesh_dir()
    if name == "fingers":
        return finger_vertices(spacing_m)
    if name == "hand":
        vertices = read_stl(assets / "grippers" / "meshes" / "panda_gripper" / "hand.stl")
    else:
        vertices = read_stl(assets / "robots" / "panda" / "meshes" / f"{name}.stl")
    return hull_samples(vertices, spacing_m)


def hull_samples(vertices, spacing_m):
    """The convex hull's vertices of `vertices` and samples on its faces at most `spacing_m` apart."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(vertices)
    points = [vertices[hull.vertices]]
    for a, b, c in vertices[hull.simplices]:
        n = int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a), np.linalg.norm(c - b)) / spacing_m))
        i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1))
        keep = i + j <= n
        u, v = i[keep] / max(n, 1), j[keep] / max(n, 1)
        points.append(a + u[:, None] * (b - a) + v[:, None] * (c - a))
    return np.concatenate(points)


def segment_distance(points, a, b):
    d = b - a
    t = np.clip((points - a) @ d / max(d @ d, 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * d), axis=1)


def capsule_volume(a, b, r):
    return np.pi * r * r * np.linalg.norm(b - a) + 4.0 / 3.0 * np.pi * r**3


def fit_one(points):
    """The smallest-volume capsule (a, b, r) containing `points`."""
    from scipy.optimize import minimize

    centre = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centre, full_matrices=False)
    along = (points - centre) @ axes[0]

    def cost(x):
        a, b = x[:3], x[3:]
        return capsule_volume(a, b, segment_distance(points, a, b).max())

    # The cost is not smooth (a maximum): several starts along the principal axis, each
    # polished by a second Nelder-Mead from its end point.
    best = None
    for shrink in (0.2, 0.45, 0.7, 0.9):
        x = np.concatenate([centre + along.min() * shrink * axes[0], centre + along.max() * shrink * axes[0]])
        for _ in range(2):
            x = minimize(cost, x, method="Nelder-Mead", options=dict(maxiter=8000, xatol=1e-6, fatol=1e-10)).x
        if best is None or cost(x) < cost(best):
            best = x
    a, b = best[:3], best[3:]
    return a, b, segment_distance(points, a, b).max()


def fit_two(points, rounds=8):
    """Two capsules covering `points` (alternating assignment, each refit on its share)."""
    centre = points.mean(axis=0)
    _, _, axes = np.linalg.svd(points - centre, full_matrices=False)
    side = (points - centre) @ axes[0] > 0
    caps = None
    for _ in range(rounds):
        caps = [fit_one(points[side]), fit_one(points[~side])]
        excess = np.stack([segment_distance(points, a, b) - r for a, b, r in caps])
        new_side = excess[0] <= excess[1]
        if (new_side == side).all():
            break
        side = new_side
    # Grow each capsule to cover the points assigned to it after the last reassignment.
    return [(a, b, segment_distance(points[s], a, b).max()) for (a, b, _), s in zip(caps, [side, ~side])]


def fit_fingers(points):
    """Two capsules per finger, its lower and upper half (one capsule over a finger's travel
    would be 31 mm thick where the finger is 20 mm): `points` as `finger_vertices` orders them."""
    n = len(points) // 2
    capsules = []
    for finger in (points[:n], points[n:]):
        z = np.median(finger[:, 2])
        capsules += [fit_one(finger[finger[:, 2] <= z]), fit_one(finger[finger[:, 2] > z])]
    return capsules


def outside_m(points, capsules):
    """How far the furthest point lies outside the union of `capsules` shrunk by GROW_M
    (m; ≤ 0: covered)."""
    return np.min([segment_distance(points, np.array(a), np.array(b)) - (r - GROW_M) for a, b, r in capsules], axis=0).max()


def grow_to_cover(points, capsules):
    """`capsules` with radii grown so that together they contain `points`, plus GROW_M."""
    excess = np.stack([segment_distance(points, a, b) - r for a, b, r in capsules])
    owner = excess.argmin(axis=0)
    out = []
    for k, (a, b, r) in enumerate(capsules):
        mine = points[owner == k]
        need = segment_distance(mine, a, b).max() if len(mine) else r
        out.append((a, b, max(r, need) + GROW_M))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--check", action="store_true", help="check make_dual_panda_urdf.CAPSULES instead of fitting")
    args = p.parse_args()
    if args.check:
        worst = 0.0
        for name, capsules in urdf.CAPSULES.items():
            out = outside_m(link_vertices(name), capsules)
            worst = max(worst, out)
            print(f"{name:6} {len(capsules)} capsule(s): the hull point furthest out is {(out - GROW_M) * 1000:+.2f} mm from their surface (negative: inside)")
        if worst > TOLERANCE_M:
            print(f"a hull point lies {(worst - GROW_M) * 1000:+.2f} mm from its link's capsules' surface, less than {GROW_M * 1000} mm inside", file=sys.stderr)
            return 1
        return 0
    print("CAPSULES = {")
    for name in urdf.CAPSULES:
        points = link_vertices(name, FIT_SPACING_M)
        if name == "fingers":
            capsules = fit_fingers(points)
        else:
            capsules = [fit_one(points)]
            if name in TWO_CAPSULES:
                two = fit_two(points)
                if sum(capsule_volume(*c) for c in two) < capsule_volume(*capsules[0]):
                    capsules = two
        capsules = grow_to_cover(link_vertices(name), capsules)
        # Radii rounded up to 0.1 mm, so the printed table still covers the hull.
        rows = []
        for a, b, r in capsules:
            rows.append(f"(({a[0]:.4f}, {a[1]:.4f}, {a[2]:.4f}), ({b[0]:.4f}, {b[1]:.4f}, {b[2]:.4f}), {np.ceil(r * 1e4) / 1e4:.4f})")
        print(f'    "{name}": [{", ".join(rows)}],')
    print("}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
