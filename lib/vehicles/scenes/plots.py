"""Figures of the vehicle world: renders of the families, keypoints and planar faces on renders,
the medoids and the families' overlaid silhouettes, the grid rig, and images with their truth."""

from __future__ import annotations

import cv2
import matplotlib.pyplot as plt
import numpy as np

from ..meshes.model import FAMILIES, KEYPOINT_NAMES, PLANES, plane_indices
from .camera import Intrinsics, viewpoint_pose
from .render import Instance, Lighting, Renderer, keypoint_visibility

PLANE_COLOURS: dict[str, tuple[float, float, float]] = {
    "left": (0.12, 0.47, 0.71), "right": (0.84, 0.15, 0.16), "roof": (0.17, 0.63, 0.17),
    "front": (1.0, 0.5, 0.05), "back": (0.58, 0.4, 0.74)}


#: The light of the figures' renders.
FIGURE_LIGHT = Lighting(sun_azimuth_deg=60.0, sun_elevation_deg=45.0, sun_intensity=1.0,
                        ambient=0.35)


def _view(model, renderer: Renderer, azimuth: float, elevation: float, focal_px: float,
          light: Lighting = FIGURE_LIGHT):
    lo, hi = model.vertices.min(axis=0), model.vertices.max(axis=0)
    centre = (lo + hi) / 2
    pose = viewpoint_pose(azimuth, elevation, 3.0 * float(hi[0] - lo[0]), centre)
    intr = Intrinsics.centred(renderer.width, renderer.height, focal_px)
    renderer.set_scene([Instance(model.vertices, model.faces, model.face_colours(), 1)])
    return pose, intr, renderer.render(pose, intr, light)


def family_gallery(world, per_family: int, *, size: int = 160):
    """RGB renders (azimuth 40, elevation 20) of the first ``per_family`` models of each
    family, the medoid first."""
    fig, axes = plt.subplots(len(FAMILIES), per_family, figsize=(1.7 * per_family, 5.4),
                             squeeze=False)
    with Renderer(size, size) as renderer:
        for row, family in enumerate(FAMILIES):
            ids = world.models.loc[world.models["family"] == family, "model_id"].tolist()
            medoid = world.medoids[family]
            ids = [medoid] + [i for i in ids if i != medoid]
            for col in range(per_family):
                ax = axes[row, col]
                ax.axis("off")
                if col >= len(ids):
                    continue
                model = world.model(ids[col])
                _, _, out = _view(model, renderer, 40.0, 20.0, 3.0 * size)
                ax.imshow(out.rgb)
                label = f"{family} {ids[col]}" + (" (medoid)" if ids[col] == medoid else "")
                ax.set_title(label + (", textured" if model.textured else ""), fontsize=7)
    fig.tight_layout()
    return fig


def keypoints_and_planes(model, *, azimuths=(40.0, 140.0, 230.0, 320.0), size: int = 192):
    """The model from a few azimuths with its planar faces (filled keypoint polygons, drawn
    where the face turns towards the camera) and its 12 keypoints (filled: seen by the z-buffer;
    hollow: hidden)."""
    fig, axes = plt.subplots(1, len(azimuths), figsize=(3.2 * len(azimuths), 3.4))
    lo, hi = model.vertices.min(axis=0), model.vertices.max(axis=0)
    centre = (lo + hi) / 2
    with Renderer(size, size) as renderer:
        for ax, az in zip(np.atleast_1d(axes), azimuths, strict=True):
            pose, intr, out = _view(model, renderer, az, 20.0, 3.0 * size)
            image = out.rgb.astype(np.float32) / 255
            uv, visible = keypoint_visibility(model.keypoints, pose, intr, out.depth)
            camera = pose[:3, 3]
            for plane in PLANES:
                pts = model.keypoints[plane_indices(plane)]
                normal = np.linalg.svd(pts - pts.mean(axis=0))[2][-1]
                if np.dot(normal, pts.mean(axis=0) - centre) < 0:
                    normal = -normal
                if np.dot(normal, camera - pts.mean(axis=0)) <= 0:
                    continue
                layer = np.zeros(image.shape[:2], dtype=np.uint8)
                poly = np.round((uv[plane_indices(plane)] - 0.5) * 16).astype(np.int32)
                cv2.fillPoly(layer, [poly], 1, shift=4)
                a = 0.45 * layer[..., None]
                image = image * (1 - a) + a * np.array(PLANE_COLOURS[plane])
            ax.imshow(np.clip(image, 0, 1))
            ax.scatter(uv[visible, 0] - 0.5, uv[visible, 1] - 0.5, s=14, c="yellow",
                       edgecolors="black", linewidths=0.6)
            ax.scatter(uv[~visible, 0] - 0.5, uv[~visible, 1] - 0.5, s=14, facecolors="none",
                       edgecolors="black", linewidths=0.6)
            ax.set_title(f"azimuth {az:.0f}", fontsize=8)
            ax.axis("off")
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.6) for c in PLANE_COLOURS.values()]
    fig.legend(handles, list(PLANE_COLOURS), loc="lower center", ncol=5, fontsize=8)
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def medoids(world):
    """Each family's medoid in its two standard views (the HOG inputs)."""
    fig, axes = plt.subplots(len(FAMILIES), 2, figsize=(4.2, 6.2), squeeze=False)
    for row, family in enumerate(FAMILIES):
        medoid = world.medoids[family]
        for col, view in enumerate(("front", "side")):
            ax = axes[row, col]
            ax.imshow(world.standard[view][medoid], cmap="gray", vmin=0, vmax=255)
            ax.set_title(f"{family} medoid {medoid}: {view}", fontsize=8)
            ax.axis("off")
    fig.tight_layout()
    return fig


def family_silhouettes(world):
    """Fig. 4.17(c): every family's side and front silhouettes overlaid (grey: the share of the
    family's models covering a pixel), with the medoid's outline in red."""
    fig, axes = plt.subplots(2, len(FAMILIES), figsize=(9, 5.2), squeeze=False)
    for col, family in enumerate(FAMILIES):
        ids = world.models.loc[world.models["family"] == family, "model_id"].to_numpy()
        for row, view in enumerate(("side_mask", "front_mask")):
            masks = world.standard[view][ids].astype(np.float32)
            ax = axes[row, col]
            ax.imshow(masks.mean(axis=0), cmap="gray_r", vmin=0, vmax=1)
            medoid = world.standard[view][world.medoids[family]].astype(np.uint8)
            contours, _ = cv2.findContours(medoid, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
            for c in contours:
                ax.plot(c[:, 0, 0], c[:, 0, 1], color="red", linewidth=1)
            ax.set_title(f"{family} ({len(ids)} models), {view.split('_')[0]}", fontsize=8)
            ax.axis("off")
    fig.tight_layout()
    return fig


def grid_rig(world, examples: int = 4):
    """Sec. 4.3.3's rig from above (cameras, targets, the model's footprint, in pose-world
    units) and a few of its images with their masks' outlines."""
    rig = world.settings.grid
    fig = plt.figure(figsize=(3 + 2 * examples, 3.2))
    ax = fig.add_subplot(1, examples + 1, 1)
    cams, targets = rig.camera_positions(), rig.target_positions()
    ax.scatter(cams[:, 0], cams[:, 1], s=8, label="cameras (1.5 high)")
    ax.scatter(targets[:, 0], targets[:, 1], s=8, c="red", label="targets")
    ax.add_patch(plt.Rectangle((-3, -1.3), 6, 2.6, fill=False, color="black"))
    ax.set(aspect="equal", xlabel="x", ylabel="y")
    ax.legend(fontsize=6, loc="upper right")
    views = world.pose_views.iloc[np.linspace(0, len(world.pose_views) - 1, examples).astype(int)]
    for k, (_, view) in enumerate(views.iterrows()):
        image = cv2.imread(str(world.root / "pose" / view["image"]))[..., ::-1]
        mask = cv2.imread(str(world.root / "pose" / view["mask"]), cv2.IMREAD_GRAYSCALE)
        a = fig.add_subplot(1, examples + 1, k + 2)
        a.imshow(image)
        contours, _ = cv2.findContours((mask > 0).astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_NONE)
        for c in contours:
            a.plot(c[:, 0, 0], c[:, 0, 1], color="lime", linewidth=0.8)
        a.set_title(f"model {view['model_id']}, family {FAMILIES[view['family_id']]}",
                    fontsize=7)
        a.axis("off")
    fig.tight_layout()
    return fig


def truth_samples(world, rig: str, count: int = 3):
    """Images of a rig (``pose`` or ``novelview``) beside their truth: instance mask, depth,
    normals (camera frame, (n + 1) / 2), and the keypoints (filled: visible)."""
    keypoints = world.keypoints[world.keypoints["rig"] == rig]
    if rig == "pose":
        names = [v.split("/")[1][:-4] for v in world.pose_views["image"]]
        files = {n: world.root / "pose" / "images" / f"{n}.png" for n in names}
    else:
        names = [v.split("/")[1][:-4] for v in world.turntable_views["image"]]
        files = {n: world.root / "novelview" / v for n, v in
                 zip(names, world.turntable_views["image"], strict=True)}
    chosen = [names[i] for i in np.linspace(0, len(names) - 1, count).astype(int)]
    fig, axes = plt.subplots(count, 4, figsize=(8.4, 2.2 * count), squeeze=False)
    for row, name in enumerate(chosen):
        image = cv2.imread(str(files[name]))[..., ::-1]
        with np.load(world.root / "_truth" / rig / f"{name}.npz") as truth:
            instance = truth["instance"]
            depth = truth["depth"].astype(np.float32)
            normals = truth["normals"].astype(np.float32) if "normals" in truth.files else None
        if normals is None:  # the novel-view set keeps its normals as the 2.5-D sketch
            sketch = files[name].parent.parent / f"normal_{files[name].parent.name}" / \
                files[name].name
            normals = cv2.imread(str(sketch))[..., ::-1].astype(np.float32) / 255 * 2 - 1
        kp = keypoints[keypoints["image"] == name].set_index("keypoint").loc[list(KEYPOINT_NAMES)]
        panels = [image, instance > 0, depth, np.where((instance > 0)[..., None],
                                                       (normals + 1) / 2, 0)]
        titles = ["RGB + keypoints", "silhouette", "depth (m)", "normals"]
        for col, (panel, title) in enumerate(zip(panels, titles, strict=True)):
            ax = axes[row, col]
            shown = ax.imshow(panel, cmap="viridis" if col == 2 else "gray")
            if col == 2:
                fig.colorbar(shown, ax=ax, fraction=0.046)
            if col == 0:
                seen = kp["visible"].to_numpy(bool)
                ax.scatter(kp["u"][seen] - 0.5, kp["v"][seen] - 0.5, s=10, c="yellow",
                           edgecolors="black", linewidths=0.5)
                ax.scatter(kp["u"][~seen] - 0.5, kp["v"][~seen] - 0.5, s=10,
                           facecolors="none", edgecolors="red", linewidths=0.5)
            ax.set_title(f"{name}: {title}" if col == 0 else title, fontsize=7)
            ax.axis("off")
    fig.tight_layout()
    return fig


def sva_distributions(entities):
    """Fig. 4.9: yaw (a) and distance (b) of the entities seen in both views."""
    both = entities[entities["in_both"]]
    fig, axes = plt.subplots(1, 2, figsize=(8, 2.8))
    axes[0].hist(both["yaw"], bins=36, range=(0, 360))
    axes[0].set(xlabel="yaw relative to the ego (degrees)", ylabel="boxes")
    axes[1].hist(both["distance"], bins=25, range=(5, 30))
    axes[1].set(xlabel="distance (m)", ylabel="boxes")
    fig.tight_layout()
    return fig


def sva_pair(root, entities, *, run: int = 0, frame: int = 0):
    """One dashboard frame and its bird's-eye frame with the boxes of the entities seen in
    both views (green) and of the filter's rejects (red: occluded or truncated)."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 2.8))
    rows = entities[(entities["run"] == run) & (entities["frame"] == frame) & entities["in_both"]]
    for ax, view, name in ((axes[0], "f", "frontal"), (axes[1], "b", "birdeye")):
        image = cv2.imread(str(root / "sva" / "frames" / f"{run:03d}_{frame:04d}_{view}.jpg"))
        h, w = image.shape[:2]
        ax.imshow(image[..., ::-1])
        for _, r in rows.iterrows():
            bad = r["occluded"] or r["truncated"]
            x0, y0 = r[f"{name}_x_min"] * w, r[f"{name}_y_min"] * h
            x1, y1 = r[f"{name}_x_max"] * w, r[f"{name}_y_max"] * h
            ax.add_patch(plt.Rectangle((x0 - 0.5, y0 - 0.5), x1 - x0, y1 - y0, fill=False,
                                       color="red" if bad else "lime", linewidth=1))
        ax.set_title("dashboard" if view == "f" else "bird's-eye", fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig


def traffic_frames(root, sequences, *, frame: int = 1):
    """A frame of each traffic sequence with its truth boxes (identity numbers) and the
    region of interest's outline."""
    from .traffic import read_mot

    fig, axes = plt.subplots(1, len(sequences), figsize=(3.2 * len(sequences), 2.2),
                             squeeze=False)
    for ax, seq in zip(axes[0], sequences, strict=True):
        image = cv2.imread(str(root / "traffic" / seq / "img1" / f"{frame:06d}.jpg"))[..., ::-1]
        roi = cv2.imread(str(root / "traffic" / seq / "roi.png"), cv2.IMREAD_GRAYSCALE)
        ax.imshow(image)
        contours, _ = cv2.findContours((roi > 0).astype(np.uint8), cv2.RETR_EXTERNAL,
                                       cv2.CHAIN_APPROX_NONE)
        for c in contours:
            ax.plot(c[:, 0, 0], c[:, 0, 1], color="cyan", linewidth=0.8)
        gt = read_mot(root / "_truth" / "traffic" / seq / "gt" / "gt.txt")
        for _, r in gt[gt["frame"] == frame].iterrows():
            ax.add_patch(plt.Rectangle((r["left"] - 1.5, r["top"] - 1.5), r["width"],
                                       r["height"], fill=False, color="lime", linewidth=0.8))
            ax.text(r["left"] - 1, r["top"] - 2, str(int(r["id"])), color="yellow", fontsize=6)
        ax.set_title(seq, fontsize=8)
        ax.axis("off")
    fig.tight_layout()
    return fig
