"""`run --video`: episode.mp4, the camera (true goal green, the plan in orange) beside a top-down
view of the traffic, one frame per simulation step (10 fps: real time)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from cosim.pictures import shade_goal
from lego_protocol import geometry as geo
from sumo_scenarios.topdown import Canvas, draw_net

VEHICLE_BGR = {"car": (170, 90, 40), "van": (40, 140, 200), "bus": (30, 190, 220), "bike": (150, 60, 160),
               "pedestrian": (60, 200, 60)}
PARKED_BGR = (150, 150, 150)
EGO_BGR = (30, 30, 220)
GOAL_BGR = (80, 80, 230)
PLAN_BGR = (40, 150, 250)
LEGEND = [("ego", EGO_BGR), ("car", VEHICLE_BGR["car"]), ("van", VEHICLE_BGR["van"]), ("bus", VEHICLE_BGR["bus"]),
          ("bike", VEHICLE_BGR["bike"]), ("person", VEHICLE_BGR["pedestrian"]), ("parked", PARKED_BGR), ("goal", GOAL_BGR),
          ("plan", PLAN_BGR)]


def draw_traffic(canvas: Canvas, vehicles, ego_corners: np.ndarray | None = None) -> None:
    for v in vehicles:
        canvas.fill(v.corners(), PARKED_BGR if v.parked else VEHICLE_BGR.get(v.cls, (90, 90, 90)))
    if ego_corners is not None:
        canvas.fill(ego_corners, EGO_BGR)


def draw_legend(img: np.ndarray, items=LEGEND, corner=(8, 8)) -> None:
    x, y = corner
    w = 16 + 9 * max(len(n) for n, _ in items)
    cv2.rectangle(img, (x - 4, y - 4), (x + w, y + 18 * len(items)), (255, 255, 255), -1)
    cv2.rectangle(img, (x - 4, y - 4), (x + w, y + 18 * len(items)), (120, 120, 120), 1)
    for i, (name, colour) in enumerate(items):
        cy = y + 18 * i
        cv2.rectangle(img, (x, cy + 2), (x + 12, cy + 12), colour, -1)
        cv2.putText(img, name, (x + 18, cy + 12), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (30, 30, 30), 1, cv2.LINE_AA)


class EpisodeVideo:
    def __init__(self, path: Path, netmap, start_xy, goal_region: np.ndarray, height_px: int = 480,
                 fps: float = 10.0, margin_m: float = 60.0):
        pts = np.vstack([np.atleast_2d(start_xy), goal_region])
        self.base = Canvas.fit(pts.min(0), pts.max(0), max_px=height_px, margin_m=margin_m)
        draw_net(netmap, self.base, labels=False)
        self.path, self.fps, self.height = Path(path), fps, height_px
        self._writer = None
        self.frames = 0

    def add(self, world, renderer, goal, plan_xy: np.ndarray | None) -> None:
        e = world.ego
        pose = (e.x_m, e.y_m, e.yaw_rad)
        vehicles = world.road_users()
        cam = renderer.render(pose, vehicles, world.tl_states(), frame_index=world.step_index, with_labels=False).image
        cam = shade_goal(cam, renderer.goal_mask(pose, goal.region))
        if plan_xy is not None and len(plan_xy) >= 2:
            local = geo.world_to_local(plan_xy, pose)
            uv, ok = renderer.cam.project(np.column_stack([local, np.zeros(len(local))]))
            pts = np.round(uv[ok]).astype(np.int32)
            if len(pts) >= 2:
                cv2.polylines(cam, [pts], False, PLAN_BGR, 2, cv2.LINE_AA)
        cv2.putText(cam, f"t={world.sim_time_s:.1f}s v={e.speed_mps:.1f}m/s", (8, 22), cv2.FONT_HERSHEY_SIMPLEX,
                    0.6, (255, 255, 255), 2, cv2.LINE_AA)
        top = Canvas(self.base.image.copy(), self.base.origin, self.base.px_per_m)
        top.fill(goal.region, GOAL_BGR)
        if plan_xy is not None and len(plan_xy) >= 2:
            top.line(plan_xy, PLAN_BGR, 2)
        draw_traffic(top, vehicles, world.ego_corners())
        draw_legend(top.image)
        h = self.height
        cam = cv2.resize(cam, (int(round(cam.shape[1] * h / cam.shape[0])), h))
        side = cv2.resize(top.image, (int(round(top.image.shape[1] * h / top.image.shape[0])), h))
        frame = np.hstack([cam, side])
        frame = frame[:, : frame.shape[1] // 2 * 2]  # codecs want even sizes
        if self._writer is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._writer = cv2.VideoWriter(str(self.path), cv2.VideoWriter_fourcc(*"mp4v"), self.fps,
                                           (frame.shape[1], frame.shape[0]))
            if not self._writer.isOpened():
                raise RuntimeError(f"cannot write {self.path}: OpenCV has no mp4v encoder here")
        self._writer.write(frame)
        self.frames += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
