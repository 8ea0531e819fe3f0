"""Shadow mode: the learned explorer decides along a recorded log, nothing is driven.

``maslam replay LOG --decide`` replays the log through SLAM as usual; every
``every_keyframes`` new keyframes, :class:`ShadowDecider` takes the current SLAM map and
pose and asks an explorer (default ``ma-slam``: structured map + policy + AOU) where it
would go next. Each decision is stored relative to the keyframe it was taken at, so the
final figure draws it where that keyframe ends up after all loop closures.

Outputs (beside the replay's own): ``decisions.json`` (one entry per decision: log
time, keyframe, pose, raw policy target, AOU point, approach target, AOU reason, number
of boundary points; all world metres in the FINAL map frame) and ``decisions.png``
(the final map, the trajectory, each decision as an arrow from the robot to its
waypoint, the raw targets, and the boundary points L of the last decision).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from maslam.slam import pose2
from maslam.slam.pipeline import SlamPipeline
from maslam.structure.state import StructureState

log = logging.getLogger(__name__)


@dataclass
class ShadowDecision:
    """One decision, in the frame of keyframe ``keyframe`` as estimated at the time."""

    stamp_ns: int
    keyframe: int
    kf_pose_then: NDArray[np.float64]
    pose: NDArray[np.float64]
    raw: NDArray[np.float64] | None
    look_at: NDArray[np.float64] | None
    target: NDArray[np.float64] | None
    reason: str
    n_boundary: int
    latency_ms: float
    boundary: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))


class ShadowDecider:
    """The ``on_scan`` hook of :func:`maslam.slam.replay.replay_log` that decides."""

    def __init__(self, explorer: Any, *, every_keyframes: int = 20) -> None:
        if every_keyframes < 1:
            raise ValueError("every_keyframes must be >= 1")
        self.explorer = explorer
        self.every = int(every_keyframes)
        self.state = StructureState(getattr(explorer, "structure", None))
        self.decisions: list[ShadowDecision] = []
        self._next_kf = self.every
        self._last_stamp = 0

    def __call__(self, slam: SlamPipeline, pose: NDArray[np.float64]) -> None:
        n_kf = int(slam.stats["keyframes"])
        if n_kf < self._next_kf:
            return
        self._next_kf = n_kf + self.every
        from maslam.structure.structured_map import StructuredMap

        grid = slam.grid()
        kf = n_kf - 1
        kf_pose = slam.keyframe_poses()[kf]
        times, _ = slam.trajectory()
        t0 = time.perf_counter()
        d = self.explorer.decide(grid, pose, self.state)
        ms = (time.perf_counter() - t0) * 1e3
        sm = StructuredMap.from_grid(grid, pose, self.state.params, None)
        info = d.info if d is not None else {}
        raw = info.get("raw_target")
        self.decisions.append(
            ShadowDecision(
                stamp_ns=int(times[-1]) if len(times) else 0,
                keyframe=kf,
                kf_pose_then=kf_pose.copy(),
                pose=np.asarray(pose, dtype=np.float64).copy(),
                raw=None if raw is None else np.asarray(raw, dtype=np.float64),
                look_at=None if d is None or d.look_at is None else np.asarray(d.look_at),
                target=None if d is None else np.asarray(d.target, dtype=np.float64),
                reason=str(info.get("aou_reason", "empty L" if d is None else "")),
                n_boundary=len(sm.boundary_points),
                latency_ms=ms,
                boundary=sm.boundary_points.copy(),
            )
        )

    # ------------------------------------------------------------------ outputs
    def to_final_frame(self, slam: SlamPipeline) -> list[dict[str, Any]]:
        """Every decision with its points moved by its keyframe's correction."""
        kf_now = slam.keyframe_poses()
        rows = []
        for d in self.decisions:
            corr = pose2.compose(kf_now[d.keyframe], pose2.inverse(d.kf_pose_then))

            def move(p: NDArray[np.float64] | None, corr: NDArray[np.float64] = corr) -> Any:
                if p is None:
                    return None
                return pose2.transform_points(corr, np.asarray(p).reshape(-1, 2)).tolist()

            rows.append(
                {
                    "stamp_ns": d.stamp_ns,
                    "keyframe": d.keyframe,
                    "pose": pose2.compose(corr, d.pose).tolist(),
                    "raw_target": (move(d.raw) or [None])[0],
                    "aou_point": (move(d.look_at) or [None])[0],
                    "target": (move(d.target) or [None])[0],
                    "aou_reason": d.reason,
                    "boundary_points": d.n_boundary,
                    "latency_ms": round(d.latency_ms, 2),
                    "boundary": move(d.boundary) if len(d.boundary) else [],
                }
            )
        return rows

    def write(self, slam: SlamPipeline, out: str | Path, title: str = "") -> dict[str, Any]:
        """Write ``decisions.json`` and ``decisions.png`` into ``out``; returns a summary."""
        out = Path(out)
        rows = self.to_final_frame(slam)
        (out / "decisions.json").write_text(json.dumps(rows, indent=1) + "\n")
        render_decisions(slam, rows, out / "decisions.png", title=title)
        lat = [r["latency_ms"] for r in rows]
        fired = [r for r in rows if r["aou_reason"] not in ("kept", "off", "empty L")]
        return {
            "decisions": len(rows),
            "decision_ms_mean": round(float(np.mean(lat)), 2) if lat else None,
            "aou_fired": len(fired),
            "decisions_file": str(out / "decisions.json"),
            "decisions_figure": str(out / "decisions.png"),
        }


def render_decisions(
    slam: SlamPipeline, rows: list[dict[str, Any]], png: str | Path, title: str = ""
) -> Path:
    """The final map with the trajectory, every decision and the last boundary set."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid = slam.grid()
    _, traj = slam.trajectory()
    ext = [
        grid.origin[0],
        grid.origin[0] + grid.width * grid.resolution,
        grid.origin[1],
        grid.origin[1] + grid.height * grid.resolution,
    ]
    fig, ax = plt.subplots(figsize=(8, 8))
    ax.imshow(grid.to_rgb(), extent=ext, interpolation="nearest")
    if len(traj):
        ax.plot(traj[:, 0], traj[:, 1], "-", color="tab:red", lw=0.8, label="SLAM trajectory")
    first = True
    for r in rows:
        if r["target"] is None:
            continue
        p, t = r["pose"], r["target"]
        ax.annotate(
            "",
            xy=(t[0], t[1]),
            xytext=(p[0], p[1]),
            arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 1.0},
        )
        ax.plot(
            [t[0]], [t[1]], "o", color="tab:blue", ms=4, label="chosen waypoint" if first else None
        )
        if r["raw_target"] is not None and r["aou_reason"] not in ("kept", "off"):
            ax.plot(
                [r["raw_target"][0]],
                [r["raw_target"][1]],
                "x",
                color="tab:orange",
                ms=4,
                label="raw policy target (snapped by the AOU)" if first else None,
            )
        first = False
    last = next((r for r in reversed(rows) if r["boundary"]), None)
    if last is not None:
        b = np.asarray(last["boundary"])
        ax.plot(b[:, 0], b[:, 1], "s", color="tab:green", ms=5, label="L at the last decision")
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_xlabel("x [m] (SLAM map frame)")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"shadow decisions ({len(rows)})")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=130)
    plt.close(fig)
    return Path(png)
