"""Tables 4.3 and 4.4 with 95% bootstrap intervals, Fig. 4.19(c)'s error per step, and the
thesis's statements checked on our numbers.

Per example (:func:`scores`): the class is right or not; the silhouette IoU between the observed
mask and the renderer's in/out test (``g > 0``) of the **predicted** family's medoid at the
pose (so even a perfect pose scores below 1); the geodesic rotation error (Eq. 4.15, degrees);
whether it is below pi/6; the translation error (scene units). Intervals: 95% percentile
bootstrap over the examples (``draws`` resamples, seeded); refinement gains are bootstrapped
paired (the same resample for both rows). MVE is the median, and its interval the bootstrap of
the median.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from dreyeve.study import statements as st

from .metrics import accuracy_at, geodesic, iou, translation_error

#: Table 4.3 (l.1271-1278), the thesis's values (MVE in degrees).
TABLE_4_3_THESIS: dict[str, dict[str, float]] = {
    "encoder": {"accuracy": 0.89, "miou": 0.59, "mve_deg": 5.7, "acc_pi6": 0.86},
    "encoder+refinement": {"accuracy": 0.89, "miou": 0.72, "mve_deg": 4.5, "acc_pi6": 0.90},
}
#: Table 4.4 (l.1301-1308): resolution -> (dIoU, dV, dT).
TABLE_4_4_THESIS: dict[int, tuple[float, float, float]] = {
    16: (0.00, 0.15, 0.02), 32: (0.03, -0.26, 0.00), 64: (0.05, -0.57, 0.00),
    128: (0.11, -1.03, -0.01), 256: (0.13, -1.29, -0.03)}
#: Table 4.3's metrics: name -> (per-example column, statistic).
METRICS: dict[str, tuple[str, str]] = {"accuracy": ("correct", "mean"), "miou": ("iou", "mean"),
                                       "mve_deg": ("rot_deg", "median"),
                                       "acc_pi6": ("acc_pi6", "mean")}


def scores(rot_true: np.ndarray, t_true: np.ndarray, rot_pred: np.ndarray, t_pred: np.ndarray,
           family_true: np.ndarray, family_pred: np.ndarray, mask_true: np.ndarray,
           mask_pred: np.ndarray) -> pd.DataFrame:
    """One row per example: ``correct``, ``iou``, ``rot_deg``, ``acc_pi6``, ``t_err``."""
    err = geodesic(rot_true, rot_pred)
    return pd.DataFrame({"correct": (np.asarray(family_true) == np.asarray(family_pred)) * 1.0,
                         "iou": iou(mask_true, mask_pred), "rot_deg": np.degrees(err),
                         "acc_pi6": accuracy_at(err), "t_err": translation_error(t_true, t_pred)})


def _stat(values: np.ndarray, how: str, axis: int = -1) -> np.ndarray:
    return np.median(values, axis=axis) if how == "median" else values.mean(axis=axis)


def _draws(n: int, draws: int, seed: int) -> np.ndarray:
    return np.random.default_rng([seed, 173]).integers(0, n, (draws, n))


def table_4_3(rows: dict[str, pd.DataFrame], *, draws: int = 1000, seed: int = 0
              ) -> pd.DataFrame:
    """Table 4.3: per row (``encoder``, ``encoder+refinement``, ...) each metric with
    ``_lo`` / ``_hi`` (95% bootstrap) and ``_thesis``; ``examples`` scored."""
    out = []
    for name, table in rows.items():
        idx = _draws(len(table), draws, seed)
        row: dict = {"model": name, "examples": len(table)}
        for metric, (col, how) in METRICS.items():
            v = table[col].to_numpy(float)
            row[metric] = float(_stat(v, how))
            row[f"{metric}_lo"], row[f"{metric}_hi"] = np.percentile(_stat(v[idx], how),
                                                                     [2.5, 97.5])
            row[f"{metric}_thesis"] = TABLE_4_3_THESIS.get(name, {}).get(metric, np.nan)
        out.append(row)
    return pd.DataFrame(out).set_index("model")


def gain(before: pd.DataFrame, after: pd.DataFrame, col: str, how: str, *, draws: int,
         seed: int) -> tuple[float, float, float]:
    """``stat(after) - stat(before)`` over the same examples and its paired 95% interval."""
    a, b = after[col].to_numpy(float), before[col].to_numpy(float)
    idx = _draws(len(a), draws, seed)
    boot = _stat(a[idx], how) - _stat(b[idx], how)
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return float(_stat(a, how) - _stat(b, how)), float(lo), float(hi)


def gains(before: pd.DataFrame, after: pd.DataFrame, *, draws: int = 1000, seed: int = 0
          ) -> dict[str, tuple[float, float, float]]:
    """The refinement's gain per Table 4.3 metric, plus ``t_err`` (mean)."""
    out = {m: gain(before, after, col, how, draws=draws, seed=seed)
           for m, (col, how) in METRICS.items()}
    out["t_err"] = gain(before, after, "t_err", "mean", draws=draws, seed=seed)
    return out


def table_4_4(per_resolution: dict[int, tuple[pd.DataFrame, pd.DataFrame]], *,
              draws: int = 1000, seed: int = 0) -> pd.DataFrame:
    """Table 4.4: per render resolution the refinement's gains in mean IoU, median viewpoint
    error (degrees) and mean translation error, each with its paired 95% interval, and the
    thesis's values (its dV unit is not stated: degrees assumed)."""
    rows = []
    for res, (before, after) in sorted(per_resolution.items()):
        row: dict = {"resolution": res, "examples": len(before)}
        for name, col, how in (("d_iou", "iou", "mean"), ("d_v_deg", "rot_deg", "median"),
                               ("d_t", "t_err", "mean")):
            row[name], row[f"{name}_lo"], row[f"{name}_hi"] = gain(before, after, col, how,
                                                                   draws=draws, seed=seed)
        th = TABLE_4_4_THESIS.get(res, (np.nan,) * 3)
        row.update({"d_iou_thesis": th[0], "d_v_thesis": th[1], "d_t_thesis": th[2]})
        rows.append(row)
    return pd.DataFrame(rows)


def error_by_step(rot_true: np.ndarray, rotations: np.ndarray, t_true: np.ndarray,
                  translations: np.ndarray) -> pd.DataFrame:
    """Fig. 4.19(c): per refinement step the mean and median rotation error (degrees) and the
    mean translation error over the examples.

    Args:
        rotations: ``(N, S + 1, 3, 3)``; translations ``(N, S + 1, 3)``.
    """
    err = np.degrees(geodesic(rot_true[:, None], rotations))
    terr = translation_error(t_true[:, None], translations)
    return pd.DataFrame({"step": np.arange(err.shape[1]), "rot_deg_mean": err.mean(0),
                         "rot_deg_median": np.median(err, 0), "t_err_mean": terr.mean(0)})


def statements(table: pd.DataFrame, g: dict[str, tuple[float, float, float]],
               t44: pd.DataFrame, steps: pd.DataFrame, fidelity: pd.DataFrame | None = None
               ) -> pd.DataFrame:
    """Sec. 4.3.3's claims on our numbers (:data:`dreyeve.study.statements.STATEMENT_COLUMNS`).

    A gain "holds" when it goes the thesis's way, and is decided when its paired 95% interval
    excludes 0; the resolution trend holds when Kendall's tau of the IoU gain against the
    resolution is positive (decided by :func:`~dreyeve.study.statements.trend_decides`); the
    steps claim holds when the mean error falls from the first to the last step. With
    ``fidelity`` (:func:`renderer_fidelity`), Fig. 4.19(a)'s: the mesh renderer (render
    mesh) matches pyvista better than the voxel renderer at every resolution (decided from 30
    images). Fig. 4.19(b)'s timing claim is left to ``benchmarks/bench_rasterizer.py``: this
    table is replayed by nbval and holds no wall-clock figure."""
    enc, ref = "encoder", "encoder+refinement"
    th = TABLE_4_3_THESIS
    rows = []
    for metric, label, better in (("miou", "mIoU", 1), ("mve_deg", "the median viewpoint error",
                                                        -1), ("acc_pi6", "Acc at pi/6", 1)):
        d, lo, hi = g[metric]
        rows.append((f"refinement improves {label} (Table 4.3, l.1297)",
                     f"{th[enc][metric]:g} -> {th[ref][metric]:g}",
                     f"{table.loc[enc, metric]:.3f} -> {table.loc[ref, metric]:.3f}; "
                     f"gain {d:+.3f} [{lo:+.3f}, {hi:+.3f}]",
                     bool(d * better > 0), st.intervals_decide((lo, hi), (0.0, 0.0),
                                                               "gain vs 0")))
    ordered = t44.sort_values("resolution")
    import scipy.stats as sps

    tau = (float(sps.kendalltau(ordered["resolution"], ordered["d_iou"]).statistic)
           if len(ordered) >= 2 else np.nan)
    rows.append(("a larger render resolution gives a larger IoU gain (Table 4.4, l.1299)",
                 "dIoU +0.00 at 16 px to +0.13 at 256 px",
                 ", ".join(f"{r} px {v:+.3f}" for r, v in zip(ordered["resolution"],
                                                            ordered["d_iou"], strict=True))
                 + f"; Kendall tau {tau:+.2f}",
                 bool(np.isfinite(tau) and tau > 0),
                 st.trend_decides(ordered["d_iou"].to_numpy(), "resolutions")))
    low = ordered.iloc[0]
    rows.append((f"the lowest resolution ({int(low['resolution'])} px) hardly helps IoU "
                 "(Table 4.4)", "+0.00 at 16 px",
                 f"{low['d_iou']:+.3f} [{low['d_iou_lo']:+.3f}, {low['d_iou_hi']:+.3f}]",
                 bool(low["d_iou_lo"] <= 0.0 <= low["d_iou_hi"] or abs(low["d_iou"]) < 0.01),
                 st.count_decides(int(low["examples"]), 30, "examples")))
    first, last = steps.iloc[0], steps.iloc[-1]
    rows.append(("the viewpoint error keeps falling with more steps (Fig. 4.19(c), l.1313)",
                 "falls over the steps (values only in the figure)",
                 f"mean {first['rot_deg_mean']:.2f} deg at step 0, "
                 f"{last['rot_deg_mean']:.2f} at step {int(last['step'])}",
                 bool(last["rot_deg_mean"] < first["rot_deg_mean"]),
                 st.intervals_decide(g["mve_deg"][1:], (0.0, 0.0), "MVE gain vs 0")))
    if fidelity is not None and len(fidelity):
        f = fidelity.sort_values("resolution")
        mesh = f["iou_render_mesh"] if f["iou_render_mesh"].notna().all() else f["iou_widest"]
        rows.append(("the mesh renderer matches the true silhouette better than the 32^3 voxel "
                     "one at every resolution (Fig. 4.19(a), l.1311)",
                     "PTN's IoU flat with resolution, the mesh renderer's higher (figure only)",
                     ", ".join(f"{r} px {a:.3f} vs {b:.3f}" for r, a, b in
                               zip(f["resolution"], mesh, f["iou_voxel"], strict=True)),
                     bool((mesh > f["iou_voxel"]).all()),
                     st.count_decides(int(f["examples"].min()), 30, "images")))
    return st.statements_table(rows)


def renderer_fidelity(views, meshes: dict[int, np.ndarray], resolutions: list[int],
                      triangles: int, *, render_meshes: dict[int, np.ndarray] | None = None,
                      voxel_side: int = 32, post=None, repeats: int = 3) -> pd.DataFrame:
    """Fig. 4.19(a, b): per resolution the IoU against pyvista's hard silhouette of the same
    model and pose of this renderer's in/out test (``g > 0``; with the ``triangles`` widest of
    the model's mesh, with all its triangles, and with its render mesh, :mod:`.render_mesh`)
    and of the PTN-like voxel renderer (:mod:`.voxels`, ``voxel_side^3``, ray-max > 0.5), and
    the seconds per render of each (forward; forward and backward; pyvista's hard render; the
    voxel renderer; the frozen nano-CNN on the raw output), on ``views`` (their own models'
    meshes, ``meshes``: model id -> triangles).

    Returns:
        one row per resolution: ``resolution``, ``examples``, ``iou_widest``, ``iou_all``,
        ``iou_render_mesh``, ``iou_voxel``, ``s_forward``, ``s_backward``, ``s_pyvista``,
        ``s_voxel``, ``s_voxel_backward``, ``s_nano``.
    """
    import time

    import torch

    from vehicles.scenes.camera import Intrinsics
    from vehicles.scenes.render import Instance, Renderer

    from . import voxels
    from .rasterizer import render, scaled_K, widest_triangles

    size = views.masks.shape[-1]
    grids = {int(m): torch.tensor(voxels.occupancy(meshes[int(m)], voxel_side))
             for m in np.unique(views.model_id)}

    def timed(fn) -> float:
        started = time.perf_counter()
        fn()
        return time.perf_counter() - started

    rows = []
    for res in resolutions:
        k = scaled_K(views.K, res / size)
        kt = torch.tensor(k, dtype=torch.float32)
        intr = Intrinsics(res, res, k[0, 0], k[1, 1], k[0, 2], k[1, 2])
        ious: dict[str, list[float]] = {"widest": [], "all": [], "render_mesh": [], "voxel": []}
        times: dict[str, list[float]] = {n: [] for n in ("forward", "backward", "pyvista",
                                                         "voxel", "voxel_backward", "nano")}
        with Renderer(res, res) as r:
            for m, pose in zip(views.model_id, views.poses, strict=True):
                tri = meshes[int(m)]
                faces = np.arange(len(tri) * 3).reshape(-1, 3)
                r.set_scene([Instance(tri.reshape(-1, 3), faces,
                                      np.full((len(tri), 3), 200, np.uint8), 1)])
                started = time.perf_counter()
                truth = r.render(pose, intr, near=0.1, far=100.0, normals=False).silhouette
                times["pyvista"].append(time.perf_counter() - started)
                p = torch.tensor(pose[None], dtype=torch.float32, requires_grad=True)
                wide = torch.tensor(widest_triangles(tri, triangles), dtype=torch.float32)
                grid = grids[int(m)]
                for _ in range(repeats):
                    with torch.no_grad():
                        times["forward"].append(timed(lambda: render(wide, p, kt, res, res)))
                        times["voxel"].append(timed(lambda: voxels.render(grid, p, kt, res,
                                                                          res)))
                    times["backward"].append(timed(
                        lambda: render(wide, p, kt, res, res).sum().backward()))
                    times["voxel_backward"].append(timed(
                        lambda: voxels.render(grid, p, kt, res, res).sum().backward()))
                with torch.no_grad():
                    g = render(wide, p, kt, res, res)
                    if post is not None:
                        for _ in range(repeats):
                            times["nano"].append(timed(lambda: post(g[:, None])))
                    ious["widest"].append(float(iou(truth, g[0].numpy() > 0)))
                    full = render(torch.tensor(tri, dtype=torch.float32), p, kt, res, res)
                    ious["all"].append(float(iou(truth, full[0].numpy() > 0)))
                    if render_meshes is not None:
                        rm = torch.tensor(widest_triangles(render_meshes[int(m)], triangles),
                                          dtype=torch.float32)
                        ious["render_mesh"].append(float(iou(
                            truth, render(rm, p, kt, res, res)[0].numpy() > 0)))
                    vox = voxels.render(grid, p, kt, res, res)
                    ious["voxel"].append(float(iou(truth, vox[0].numpy() > 0.5)))
        row = {"resolution": res, "examples": len(views)}
        row.update({f"iou_{n}": (np.mean(v) if v else np.nan) for n, v in ious.items()})
        row.update({f"s_{n}": (np.median(v) if v else np.nan) for n, v in times.items()})
        rows.append(row)
    return pd.DataFrame(rows)


def triangle_counts(views, meshes: dict[int, np.ndarray], counts: list[int], *,
                    render_meshes: dict[int, np.ndarray] | None = None) -> pd.DataFrame:
    """Fig. 4.21 in numbers: per count of widest triangles (0: all) the mean IoU of the
    renderer's in/out test against the world's mask at the mask's size and the share of the
    mesh's area kept, for the model's mesh and (``render_meshes``) for its render mesh
    (:mod:`.render_mesh`; the share is then of the full mesh's area).

    Returns:
        one row per count: ``triangles``, ``examples``, ``iou``, ``area_share``,
        ``iou_render_mesh``, ``area_share_render_mesh``.
    """
    import torch

    from .rasterizer import render, triangle_areas, widest_triangles

    size = views.masks.shape[-1]
    k = torch.tensor(views.K, dtype=torch.float32)
    rows = []
    for n in counts:
        out: dict[str, list[float]] = {"iou": [], "area_share": [], "iou_render_mesh": [],
                                       "area_share_render_mesh": []}
        for m, pose, mask in zip(views.model_id, views.poses, views.masks, strict=True):
            tri = meshes[int(m)]
            total = triangle_areas(tri).sum()
            sources = [("", tri)]
            if render_meshes is not None:
                sources.append(("_render_mesh", render_meshes[int(m)]))
            for suffix, mesh in sources:
                kept = widest_triangles(mesh, n)
                out[f"area_share{suffix}"].append(triangle_areas(kept).sum() / total)
                with torch.no_grad():
                    g = render(torch.tensor(kept, dtype=torch.float32),
                               torch.tensor(pose[None], dtype=torch.float32), k, size, size)
                out[f"iou{suffix}"].append(float(iou(mask, g[0].numpy() > 0)))
        rows.append({"triangles": n, "examples": len(views),
                     **{c: (np.mean(v) if v else np.nan) for c, v in out.items()}})
    return pd.DataFrame(rows)


def noisy(masks: np.ndarray, pixels: int) -> np.ndarray:
    """Masks dilated (``pixels`` > 0) or eroded (< 0) by a square of side ``2 |pixels| + 1``."""
    import cv2

    if pixels == 0:
        return masks.copy()
    kernel = np.ones((2 * abs(pixels) + 1,) * 2, np.uint8)
    op = cv2.dilate if pixels > 0 else cv2.erode
    return np.stack([op(m.astype(np.uint8), kernel) > 0 for m in masks])


def refine_and_score(meshes: np.ndarray, angles: np.ndarray, translations: np.ndarray,
                     family_pred: np.ndarray, truth, s, *, observed: np.ndarray | None = None,
                     post=None, device=None, progress: bool = True) -> dict:
    """Refine from the encoder's poses and score before and after against the truth.

    Args:
        meshes: ``(N, T, 3, 3)`` the triangles drawn per example (the predicted family's
            medoid, or another surrogate).
        angles, translations: ``(N, 3)`` the starting poses.
        family_pred: ``(N,)`` the predicted families (scored as the class).
        truth: :class:`~vehicles.pose.data.PoseViews` of the examples (masks, poses, family).
        s: :class:`~vehicles.pose.refine.RefineSettings`.
        observed: the masks refinement aligns to (default: the true masks).
        post: the frozen nano-CNN (:func:`.refine.read_out`), or None.
    Returns:
        ``before`` and ``after`` (:func:`scores` tables; ``after`` at the step refinement
        returns, :func:`.refine.chosen`), ``trajectory`` (the refinement's arrays), ``steps``
        (:func:`error_by_step` of the whole trajectory), ``accepted`` (the share of examples
        whose returned pose is not the start).
    """
    from .refine import refined

    obs = truth.masks if observed is None else observed
    traj = refined(meshes, angles, translations, obs, truth.K, s, post=post, device=device,
                   progress=progress)
    return score_trajectory(traj, meshes, family_pred, truth, s, device=device)


def score_trajectory(traj: dict, meshes: np.ndarray, family_pred: np.ndarray, truth, s, *,
                     rows: np.ndarray | None = None, device=None) -> dict:
    """:func:`refine_and_score`'s scores of a refinement's trajectory (:func:`.refine.refined`'s
    dict) with the step chosen by ``s`` (:func:`.refine.chosen`), on its ``rows`` only
    (default: all; ``meshes``, ``family_pred`` and ``truth`` are those rows' already)."""
    import torch

    from .geometry import euler_zyx
    from .refine import chosen, silhouettes

    if rows is not None:
        traj = {k: v[rows] for k, v in traj.items() if k != "best"}
    traj = {**traj, "best": chosen(traj["align"], s)}
    size = truth.masks.shape[-1]
    rot_true, t_true = truth.poses[:, :3, :3], truth.poses[:, :3, 3]

    def rotations(a: np.ndarray) -> np.ndarray:
        return euler_zyx(torch.as_tensor(a, dtype=torch.float64)).numpy()

    out = {"trajectory": traj, "accepted": float(np.mean(traj["best"] > 0))}
    n = np.arange(len(traj["angles"]))
    for name, step in (("before", np.zeros(len(n), int)), ("after", traj["best"])):
        a, t = traj["angles"][n, step], traj["translations"][n, step]
        sil = silhouettes(meshes, a, t, truth.K, size, device=device)
        out[name] = scores(rot_true, t_true, rotations(a), t, truth.family, family_pred,
                           truth.masks, sil)
    out["steps"] = error_by_step(rot_true, rotations(traj["angles"]), t_true,
                                 traj["translations"])
    return out


def pose_of(angles: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """``(3, 4)`` [R t] of ZYX angles (radians) and a translation (numpy)."""
    import torch

    from .geometry import pose_matrix

    return pose_matrix(torch.as_tensor(np.asarray(angles), dtype=torch.float64),
                       torch.as_tensor(np.asarray(translation), dtype=torch.float64)).numpy()
