"""The root configuration: one model composed of each module's, loaded in one place.

Precedence (lowest first): defaults, the YAML file, environment variables named
``MASLAM__<SECTION>__<FIELD>`` (values parsed as YAML scalars), e.g.
``MASLAM__SIM__LIDAR_BEAMS=180``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from pydantic import Field, ValidationError, field_validator

from maslam.decision.config import DecisionConfig
from maslam.planning.config import PlanningConfig
from maslam.sim.config import SimConfig
from maslam.slam.config import SlamConfig, StrictModel
from maslam.slam.errors import ConfigError
from maslam.structure.config import StructureConfig

ENV_PREFIX = "MASLAM__"


class EvalConfig(StrictModel):
    coverage_thresholds: tuple[float, float] = Field(
        (0.75, 0.93), description="'mostly' and 'essentially' completed fractions"
    )
    max_time_s: float = Field(1800.0, gt=0, description="robot-time limit of one run")
    stop_at_completeness: float | None = Field(
        None,
        gt=0,
        le=1,
        description="end a run once its completeness (explored share of the explorable "
        "area, from the ground truth) reaches this fraction; a benchmark that measures "
        "time to 93 % need not run further. None: run to the natural stop or max_time_s",
    )
    explore_margin_m: float = Field(
        0.15,
        ge=0,
        description="comfort clearance (m) beyond the footprint when planning during "
        "exploration (localization error, corner cutting); tight spots fall back to less",
    )
    explore_fallback_margins_m: tuple[float, ...] = Field(
        (0.05, 0.0),
        description="margins (m) tried in turn when no path exists with explore_margin_m "
        "(a door narrowed by map noise); 0 plans at the bare footprint",
    )
    explore_squeeze_m: float = Field(
        0.05,
        ge=0,
        description="a robot shut in by map noise (see explore_trapped_fraction) decides "
        "and plans with a footprint this much smaller (m); 0 turns it off",
    )
    explore_trapped_fraction: float = Field(
        0.1,
        ge=0,
        le=1,
        description="the robot is trapped when its footprint reaches less than this "
        "fraction of the map's known free space",
    )
    explore_squeeze_frontier_m: float = Field(
        2.0,
        ge=0,
        description="the robot is also trapped when the explorer finds nothing reachable "
        "but a frontier at least this long (m) is left; 0 turns this test off",
    )
    explore_tight_speed_mps: float = Field(
        0.25, gt=0, description="speed cap (m/s) on paths planned with a fallback margin"
    )
    explore_push_spacing_m: float = Field(
        0.25,
        ge=0,
        description="physics mode: planned paths get a vertex every this many m before "
        "their vertices are pushed clear of walls (straight edges past door jambs too, "
        "against tracking error); 0: corners only. The fast robot tracks paths exactly",
    )
    explore_tight_lookahead_m: float = Field(
        0.2,
        gt=0,
        description="pure-pursuit lookahead (m) on paths planned with a fallback margin "
        "(a shorter one cuts corners less in tight doors)",
    )
    explore_body_check_m: float = Field(
        0.1,
        ge=0,
        description="physics mode: when driving this far (m) straight on would bring a scan "
        "point inside the robot's footprint (sim.robot_radius_m) although the path ahead "
        "is clear (the body off the path at a door jamb), turn in place towards the path, "
        "or stop and re-plan when already facing it; 0: off (session 35: on by default, "
        "no contacts and every run at 93 % in issue 8's 180-run benchmark; see "
        "docs/explore.md)",
    )
    explore_make_room_after: int = Field(
        8,
        ge=0,
        description="physics mode: after this many paths in a row blocked before the robot "
        "moved (wedged touching-close to a wall corner, where every new plan is blocked "
        "the same way), back off up to 0.2 m straight behind, as far as the map shows "
        "room (`room_backoffs` in metrics.json); 0: never (session 47: without it, "
        "frontier stopped at 44-46 % on a HouseExpo plan, giving up every target; 8, not "
        "4: a robot blocked 7 times in a row on the corridor bed got out by itself, and "
        "backing off there cost that run its 93 %)",
    )
    explore_retire_view_fraction: float = Field(
        0.3,
        ge=0,
        lt=1,
        description="also retire a target on the way (re-decide) once the unknown area "
        "visible from it has fallen below this fraction of what it was when chosen (the "
        "view it was chosen for has mostly been seen); 0: only when no unknown cell is "
        "left within 1 m of it (ours, session 22; 0.3 by default since session 48: "
        "shorter or level and faster runs for both explorers on issue 8's worlds, the "
        "real HouseExpo homes and the corridor bed, but ma-slam timed out at 91.8 % on "
        "one corridor office, 2 of 120 bed runs; docs/explore.md)",
    )
    explore_recheck_period_s: float = Field(
        1.0,
        gt=0,
        description="physics mode: robot seconds between the loop's looks at the map "
        "while a path is followed (coverage sampled, the target's retirement tested, the "
        "follower's map refreshed); the time and length to each completeness are read at "
        "these looks (docs/explore.md)",
    )
    explore_retire_view_min_m2: float = Field(
        0.0,
        ge=0,
        description="with explore_retire_view_fraction: a target whose visible unknown "
        "area was below this (m^2) when chosen is never retired by its view, only by the "
        "1 m test (a remnant's small view is mostly seen before the robot gets there); "
        "0: every target can be (session 49, 5 m^2: ma-slam +8.5 m a run on the corridor "
        "bed and +1.6 m on the HouseExpo homes, failures moved, not removed; "
        "docs/explore.md)",
    )

    leftover_at: list[float] = Field(
        default_factory=list,
        description="completeness levels (fractions) at which the privileged oracle plans, "
        "on the true map, the rest of the run from the robot's state to the stop fraction "
        "(default 0.93); metrics.json's leftover holds each route's length beside the path "
        "the run then drove (maslam.eval.leftover; ours, session 40); empty: off. Needs "
        "the world's truth, so only for simulated runs; each level costs one route plan",
    )

    record: str = Field(
        "",
        description="also write the run's sensor inputs (the scans and the wheel odometry at "
        "each scan, exactly as SLAM got them) as a bag in the run folder: ros1 "
        "(recording.bag), ros2-mcap or ros2-sqlite3 (the folder recording/); '' is off. "
        "`maslam replay` of it reruns the run's SLAM offline (under the same slam config "
        "to the bit, or under another); `maslam eval ate` scores that against the run's "
        "trajectory_ground_truth.tum",
    )

    @field_validator("record")
    @classmethod
    def _record_format(cls, v: str) -> str:
        from maslam.slam.writers import BAG_FORMATS

        if v and v not in BAG_FORMATS:
            raise ValueError(f"record must be '' or one of {', '.join(BAG_FORMATS)}, got {v!r}")
        return v

    @field_validator("leftover_at")
    @classmethod
    def _leftover_levels(cls, v: list[float]) -> list[float]:
        if any(not 0.0 < x < 1.0 for x in v):
            raise ValueError(f"leftover_at levels must lie in (0, 1), got {v}")
        return sorted(set(v))


class MaslamConfig(StrictModel):
    slam: SlamConfig = Field(default_factory=SlamConfig)
    structure: StructureConfig = Field(default_factory=StructureConfig)
    planning: PlanningConfig = Field(default_factory=PlanningConfig)
    sim: SimConfig = Field(default_factory=SimConfig)
    decision: DecisionConfig = Field(default_factory=DecisionConfig)
    eval: EvalConfig = Field(default_factory=EvalConfig)

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.model_dump(mode="json"), sort_keys=False)


def load_config(
    path: str | Path | None = None, env: Mapping[str, str] | None = None
) -> MaslamConfig:
    """Defaults, then ``path`` (YAML), then ``MASLAM__*`` environment overrides."""
    data: dict[str, Any] = {}
    source = "defaults"
    if path is not None:
        p = Path(path)
        source = str(p)
        if not p.is_file():
            raise ConfigError(f"{p}: config file not found")
        try:
            loaded = yaml.safe_load(p.read_text())
        except yaml.YAMLError as e:
            mark = getattr(e, "problem_mark", None)
            where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "?"
            problem = getattr(e, "problem", None) or "syntax error"
            raise ConfigError(f"{p}: invalid YAML at {where}: {problem}") from e
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ConfigError(f"{p}: a config file must be a mapping of sections")
        data = loaded
    env = os.environ if env is None else env
    for key, raw in sorted(env.items()):
        if not key.startswith(ENV_PREFIX):
            continue
        parts = [k.lower() for k in key[len(ENV_PREFIX) :].split("__") if k]
        if not parts:
            continue
        node = data
        for k in parts[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(f"environment {key}: '{k}' is not a section")
        try:
            node[parts[-1]] = yaml.safe_load(raw)
        except yaml.YAMLError as e:
            raise ConfigError(f"environment {key}: cannot parse value {raw!r}") from e
        source = f"{source} + environment"
    try:
        return MaslamConfig.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        field = ".".join(str(x) for x in err["loc"]) or "<root>"
        more = f" (and {len(e.errors()) - 1} more)" if len(e.errors()) > 1 else ""
        raise ConfigError(f"{source}: field '{field}': {err['msg']}{more}") from e
