#!/usr/bin/env python3
"""`vscan align` against Open3D's registration_icp on the same hard pairs.

Each pair: two independent surface samples of a model (N points each, area-weighted,
seeded), each cut to a partial view (a half-space keeping 80 % of the
extent along a different direction), Gaussian noise (0.2 % of the bounding-box diagonal D) and
uniform outliers in the inflated bounding box (--outliers, a fraction of the kept points); the
source is then moved by T_gt^-1 with a rotation of --angles degrees about a random axis and a
translation of 5 % of D, so T_gt takes source into target. Written as binary PLY point clouds
(no normals: both tools estimate them).

Runs, per pair:
  vscan    `vscan align SOURCE TARGET --json` (defaults: point-to-plane, Tukey, coarse to fine;
           its time is align() alone: normals, downsampling, k-d trees, ICP; file reading excluded)
  o3d-plane  normals (KNN 30) + registration_icp point-to-plane with TukeyLoss(k = 0.1 D),
           max correspondence distance 0.3 D, 60 iterations (time: registration + normals).
           Of (0.1 D, 0.05 D), (0.2 D, 0.05 D), (0.3 D, 0.1 D) only the widest converged from 30 deg.
  o3d-point  registration_icp point-to-point, same distance and iterations
and prints the rotation error (deg), translation error (fraction of D) and seconds.

Example (Debian python3-open3d 0.16):
  /usr/bin/python3 tools/peer_open3d_align.py --vscan build/tools/vscan \\
      --models ../shared/data/stanford_models/stanford-bunny.obj \\
               ../shared/data/stanford_models/dragon.ply ../shared/data/stanford_models/armadillo.obj
"""
import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import open3d as o3d


def rotation(axis, deg):
    axis = np.asarray(axis, float)
    axis /= np.linalg.norm(axis)
    return o3d.geometry.get_rotation_matrix_from_axis_angle(axis * math.radians(deg))


def sample_surface(mesh, n, rng):
    """n area-weighted uniform samples of the mesh's triangles (seeded through rng)."""
    v = np.asarray(mesh.vertices)
    f = np.asarray(mesh.triangles)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(f), size=n, p=area / area.sum())
    s, t = rng.uniform(size=(2, n))
    flip = s + t > 1
    s[flip], t[flip] = 1 - s[flip], 1 - t[flip]
    return a[tri] + s[:, None] * (b[tri] - a[tri]) + t[:, None] * (c[tri] - a[tri])


def degrade(points, rng, cut_dir, outliers, diag):
    cut_dir = np.asarray(cut_dir, float)
    cut_dir /= np.linalg.norm(cut_dir)
    d = points @ cut_dir
    keep = points[d <= d.min() + 0.8 * (d.max() - d.min())]
    keep = keep + rng.normal(0, 0.002 * diag, keep.shape)
    lo, hi = points.min(0), points.max(0)
    mid, half = 0.5 * (lo + hi), 0.6 * (hi - lo)
    n_out = int(outliers * len(keep))
    out = mid + half * rng.uniform(-1, 1, (n_out, 3))
    return np.vstack([keep, out])


def write_cloud(path, pts):
    pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    o3d.io.write_point_cloud(path, pc, write_ascii=False)


def errors(T, T_gt, diag):
    R = T[:3, :3].T @ T_gt[:3, :3]
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))
    return angle, np.linalg.norm(T[:3, 3] - T_gt[:3, 3]) / diag


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--vscan", required=True, help="path to the vscan executable")
    ap.add_argument("--models", nargs="+", required=True, help="meshes to sample (.ply/.obj/.off)")
    ap.add_argument("--points", type=int, default=40000, help="surface samples per cloud")
    ap.add_argument("--angles", type=float, nargs="+", default=[30, 45])
    ap.add_argument("--outliers", type=float, nargs="+", default=[0.2, 0.4])
    ap.add_argument("--vscan-args", default="", help="extra arguments for vscan align")
    ap.add_argument("--keep", help="directory to keep the pairs in (else a temporary one)")
    ap.add_argument("--json", help="write all rows as JSON here")
    args = ap.parse_args()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    work = args.keep or tempfile.mkdtemp(prefix="vscan_align_bench_")
    os.makedirs(work, exist_ok=True)
    rows = []
    print(f"{'pair':36s} {'method':10s} {'rot deg':>9s} {'trans/D':>9s} {'time s':>8s}")
    for model in args.models:
        mesh = o3d.io.read_triangle_mesh(model)
        if not mesh.has_triangles():
            sys.exit(f"{model}: no triangles")
        name = os.path.splitext(os.path.basename(model))[0]
        for angle in args.angles:
            for outliers in args.outliers:
                seed = int(angle * 100 + outliers * 10) + len(name)
                rng = np.random.default_rng(seed)
                a = sample_surface(mesh, args.points, rng)
                b = sample_surface(mesh, args.points, rng)
                diag = float(np.linalg.norm(a.max(0) - a.min(0)))
                tgt = degrade(a, rng, [1, 0.2, 0], outliers, diag)
                src = degrade(b, rng, [-0.3, 1, 0.4], outliers, diag)
                T_gt = np.eye(4)
                T_gt[:3, :3] = rotation(rng.normal(size=3), angle)
                T_gt[:3, 3] = rng.normal(size=3) / math.sqrt(3) * 0.05 * diag
                Tinv = np.linalg.inv(T_gt)
                src = src @ Tinv[:3, :3].T + Tinv[:3, 3]
                tag = f"{name}_{int(angle)}deg_{int(outliers * 100)}pct"
                sp, tp = os.path.join(work, tag + "_src.ply"), os.path.join(work, tag + "_tgt.ply")
                write_cloud(sp, src)
                write_cloud(tp, tgt)
                np.savetxt(os.path.join(work, tag + "_gt.txt"), T_gt)
                label = f"{tag} ({len(src)}/{len(tgt)})"

                # vscan align
                cmd = [args.vscan, "align", sp, tp, "--json"] + args.vscan_args.split()
                out = subprocess.run(cmd, capture_output=True, text=True)
                if out.returncode != 0:
                    sys.exit(f"vscan align failed: {out.stderr}")
                j = json.loads(out.stdout)
                r, t = errors(np.array(j["transform"]), T_gt, diag)
                rows.append(dict(pair=tag, method="vscan", rot=r, trans=t, seconds=j["seconds"]))

                # Open3D
                ps = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src))
                pt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt))
                reg = o3d.pipelines.registration
                crit = reg.ICPConvergenceCriteria(max_iteration=60)
                t0 = time.perf_counter()
                pt.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(30))
                loss = reg.TukeyLoss(k=0.1 * diag)
                res = reg.registration_icp(ps, pt, 0.3 * diag, np.eye(4),
                                           reg.TransformationEstimationPointToPlane(loss), crit)
                sec = time.perf_counter() - t0
                r, t = errors(res.transformation, T_gt, diag)
                rows.append(dict(pair=tag, method="o3d-plane", rot=r, trans=t, seconds=sec))
                t0 = time.perf_counter()
                res = reg.registration_icp(ps, pt, 0.3 * diag, np.eye(4),
                                           reg.TransformationEstimationPointToPoint(), crit)
                sec = time.perf_counter() - t0
                r, t = errors(res.transformation, T_gt, diag)
                rows.append(dict(pair=tag, method="o3d-point", rot=r, trans=t, seconds=sec))
                for row in rows[-3:]:
                    print(f"{label:36s} {row['method']:10s} {row['rot']:9.4f} {row['trans']:9.5f} "
                          f"{row['seconds']:8.3f}", flush=True)
                label = ""
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
