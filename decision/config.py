"""Parameters of the learned explorer and its training (paper's table as defaults).

Units: metres, square metres, seconds. The reward is
``r_t = coverage_scale * DeltaC_t - ||L_t - L_{t-1}||_2`` with DeltaC_t the newly covered
explorable area counted in cells of ``coverage_unit_m2`` (0.01 m^2: the paper's 0.1 m
resolution, whatever the grid's own) and the distance in metres (see docs/decision.md).
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from maslam.slam.config import StrictModel


class DecisionConfig(StrictModel):
    method: str = Field("frontier", description="explorer in the registry")
    coverage_scale: float = Field(
        0.02, ge=0, description="mu: weight of the coverage gain (reward per coverage unit)"
    )
    coverage_unit_m2: float = Field(
        0.01,
        gt=0,
        description="area of one coverage unit of DeltaC (m^2); 0.01 = one 0.1 m cell, the "
        "paper's resolution, so mu = 0.02 per cell = 2.0 per m^2",
    )
    episode_length: int = Field(40, ge=1, description="decisions per training episode")
    episode_done_completeness: float | None = Field(
        None,
        gt=0,
        le=1,
        description="ours, session 15: also end an episode (terminated) once the map's "
        "completeness reaches this (0.93: the benchmark's objective, distance to 93 %); "
        "null: only L empty or the decision limit",
    )
    batch_size: int = Field(32, ge=1, description="PPO minibatch size (transitions)")
    gamma: float = Field(0.99, gt=0, le=1, description="discount factor")
    learning_rate: float = Field(2.5e-4, gt=0, description="Adam learning rate")
    lstm_hidden: int = Field(32, ge=1, description="LSTM units of the recurrent policy")
    aou: bool = Field(True, description="apply the Action Optimization Unit")
    aou_refine_m: float = Field(
        0.0,
        ge=0,
        description="ours, session 10: after the AOU, take among the feasible points of L "
        "within this radius (m) of its point the one with the best boundary-gain score "
        "(path cost - 0.1 x visible unknown area); 0 keeps the paper's nearest point",
    )
    weights: str | None = Field(
        None, description="ma-slam policy file (.zip); null: decision/weights/ma-slam.zip"
    )
    # ---- PPO details the paper does not give (sb3 / sb3-contrib defaults otherwise)
    n_steps: int = Field(128, ge=2, description="rollout length per update (decisions)")
    n_epochs: int = Field(10, ge=1, description="optimisation epochs per rollout")
    gae_lambda: float = Field(0.95, gt=0, le=1)
    clip_range: float = Field(0.2, gt=0)
    ent_coef: float = Field(0.0, ge=0)
    target_kl: float | None = Field(
        None,
        gt=0,
        description="stop an update's epochs once the approximate KL to the rollout's "
        "policy exceeds 1.5x this (sb3's early stop; keeps fine-tuning near its start); "
        "null: never",
    )
    squash_actions: bool = Field(
        True,
        description="bounded actions: gSDE exploration with a tanh-squashed output, so "
        "the policy mean cannot drift past the action bound (without it, 91 % of an "
        "earlier policy's x actions sat clipped at -1)",
    )
    normalize_reward: bool = Field(
        True, description="PPO sees rewards scaled by a running return std (VecNormalize)"
    )
    action_frame: Literal["map", "robot"] = Field(
        "map",
        description="what an action is: a position in the structured map's window (map, the "
        "paper's) or an offset of up to action_radius_m from the robot (robot; every target "
        "is then snapped onto L); a policy is used in the frame it was trained in",
    )
    observation_window: Literal["map", "robot"] = Field(
        "map",
        description="what M' shows: the whole map, pooled to F x G (map, the paper's; a "
        "cell grows with the map), or a window centred on the robot at window_scale ROIs "
        "per cell (robot: a cell is always the same size, the robot always in the middle "
        "cell); a policy is used with the window it was trained with",
    )
    window_scale: int = Field(
        2,
        ge=1,
        description="robot window: ROIs per observation cell (2 with the default 0.4 m "
        "ROIs and 32 x 64 cells: 25.6 m x 51.2 m)",
    )
    action_radius_m: float = Field(
        10.0, gt=0, description="robot frame: the offset an action of 1 stands for (m)"
    )
    cnn_features: int = Field(128, ge=8, description="width of the map encoder's output")
    keypoints: int = Field(
        0,
        ge=0,
        description="spatial-softmax keypoints on the first convolution (expected positions "
        "as features; 0: none, the shape of policies trained before the option)",
    )
    geodesic_features: bool = Field(
        False,
        description="the map encoder also reads three channels computed from M' without "
        "parameters: the cells the robot reaches over free space, their path distance, "
        "the frontier cells (ours, session 11; mlp head)",
    )
    action_head: Literal["mlp", "point", "candidate"] = Field(
        "mlp",
        description="how the actor outputs its target: mlp (a linear layer on the LSTM "
        "output, the paper's), point (a heatmap over the observation cells, read out as "
        "its expected position, argmax when deterministic) or candidate (a score for each "
        "feasible point of L, which the observation then lists, read at its cell of a "
        "full-resolution CNN; the action is the chosen point's; ours, session 12; see "
        "maslam.decision.policy)",
    )
    max_candidates: int = Field(
        64,
        ge=1,
        description="candidate head: the observation lists at most this many feasible points "
        "of L, nearest first (the rest are never chosen)",
    )
    candidate_channels: int = Field(
        16, ge=4, description="candidate head: per-cell feature width of its CNN"
    )
    candidate_scores: bool = Field(
        False,
        description="candidate head: the table also gives each point its path cost from "
        "the robot (m) and the unknown area visible from it (m^2), what the rule "
        "boundary-gain trades (ours, session 13)",
    )
    candidate_prior_m: float = Field(
        0.0,
        ge=0,
        description="candidate head with the score columns: add a fixed logit per point, "
        "the rule boundary-gain's -(path_m - 0.1 view_m2) / T with this temperature T (m), "
        "masked (-1000) where the rule's filters rule a point out (the 0.3 m minimum "
        "distance, the end-game's endgame_min_view_m2); the network learns its sharpness "
        "and a residual on it that starts at zero (ours, sessions 13-14); 0: none",
    )
    candidate_sampling: Literal["gaussian", "categorical"] = Field(
        "gaussian",
        description="candidate head, how PPO samples a choice: gaussian (noise around the "
        "softmax-expected point, which the AOU snaps; sessions 12-14) or categorical (a "
        "listed point drawn from the softmax itself, its log-probability that of the "
        "rows sharing its action, and the env aims at that row; ours, session 15); a "
        "deterministic choice is the argmax row either way",
    )
    entropy_reference: Literal["uniform", "prior"] = Field(
        "uniform",
        description="what PPO's entropy bonus (ent_coef) is measured against: uniform "
        "(the usual entropy) or prior (candidate head with candidate_prior_m and "
        "categorical sampling: the bonus is -KL(policy || the rule's prior), so ent_coef "
        "weighs a KL hold on the policy's output; ours, session 23)",
    )
    endgame_min_view_m2: float = Field(
        0.0,
        ge=0,
        description="the end-game (ours, session 13): when no feasible point of L shows "
        "this much unknown area (m^2), the full-resolution frontier's points join L as "
        "candidates (the AOU's, the demonstrator's, the candidate table's); 0: off",
    )
    boundary_repair_m: float = Field(
        2.5,
        ge=0,
        description="stand-ins (ours, sessions 24 and 37): a point of L that is not feasible "
        "(no reachable cell within approach_m of its ROI centre) is replaced by the nearest "
        "feasible cell of the full-resolution frontier within this distance (m), for the "
        "candidates of the env, of ma-slam and of boundary-gain; 0: off (the shipped "
        "weights were trained with 0)",
    )
    hidden_view: bool = Field(
        False,
        description="ma-slam (ours, session 35): a candidate whose only reachable cell "
        "within approach_m is across a wall from its boundary point (a door the planner "
        "cannot pass yet) is scored with the larger of the two views, its point's and "
        "its approach cell's; off: the approach cell's only, which can show ~1 m^2 for "
        "the door to half a building",
    )
    local_first_m: float = Field(
        0.0,
        ge=0,
        description="do not leave the neighbourhood unfinished (ours, session 32; ma-slam): "
        "a candidate within this path distance (m) that shows local_first_min_view_m2, "
        "lies more than this far from the chosen point's approach cell and is not on the "
        "way there goes first (the nearest such); 0: off",
    )
    local_first_min_view_m2: float = Field(
        1.0, ge=0, description="local_first_m: the smallest view (m^2) worth going back for"
    )
    local_first_max_view_m2: float = Field(
        10.0,
        ge=0,
        description="local_first_m: the largest view (m^2) that counts as a pocket; a "
        "bigger one is a room the policy weighs itself",
    )
    local_first_detour_m: float = Field(
        1.0,
        ge=0,
        description="local_first_m: a candidate within this detour (m) of the chosen move's "
        "path is on the way, so it is not fetched first",
    )
    behind_first_m: float = Field(
        0.0,
        ge=0,
        description="finish the side you are leaving (ours, session 41; ma-slam): when the "
        "candidates behind the chosen move (over 90 degrees from its direction) that show "
        "behind_first_min_view_m2 all lie within this path distance (m) and are a remnant "
        "(behind_first_max_m2, behind_first_share), the nearest goes first; 0: off",
    )
    behind_first_min_view_m2: float = Field(
        12.0, ge=0, description="behind_first_m: the smallest view (m^2) that counts as a room"
    )
    behind_first_max_m2: float = Field(
        40.0,
        ge=0,
        description="behind_first_m: the most the candidates behind may show together (m^2)",
    )
    behind_first_share: float = Field(
        0.25,
        ge=0,
        description="behind_first_m: the most the candidates behind may show as a share of "
        "those ahead (a larger share is a wing whose entrance alone is seen, not a remnant)",
    )
    stop_min_view_m2: float = Field(
        1.0,
        ge=0,
        description="the ma-slam explorer's natural stop (ours, session 55): it stops when no "
        "candidate (a feasible point of L, or of the full-resolution L in the end-game) "
        "shows this much unknown area (m^2) from its approach cell (plus stop_view_per_m "
        "per metre of its path), as the frontier explorer drops frontiers under 0.75 m; 0: "
        "only when L is empty (before session 55: "
        "speckles of unknown kept L alive for hundreds of metres after the map was done)",
    )
    stop_view_per_m: float = Field(
        0.1,
        ge=0,
        description="the natural stop weighs the trip (ours, session 56): a candidate counts "
        "as worth it when its view is at least stop_min_view_m2 plus this many m^2 per "
        "metre of its path (0.1: a 50 m trip must show 6 m^2); 0: the view alone "
        "(session 55; ma-slam then drove 1.6x frontier's total on env2 to its stop)",
    )
    endgame_nearest_view_m2: float = Field(
        0.0,
        ge=0,
        description="the ma-slam explorer's end-game order (ours, session 56): when no "
        "candidate shows this much unknown area (m^2) from its approach cell, only remnants "
        "are left, and it takes the nearest by path among those worth their trip (see "
        "stop_view_per_m), as the frontier explorer does; 0: off (the policy's choice to "
        "the end)",
    )
    point_channels: int = Field(8, ge=4, description="point head: per-cell embedding width")
    point_log_std: float = Field(
        -2.0, description="point head: initial log std of the Gaussian action noise"
    )
    torch_threads: int = Field(
        1,
        ge=1,
        description="torch intra-op threads for training and inference; the network is tiny "
        "and 2 threads on shared cores made one forward pass ~60x slower (14 ms vs 0.2 ms)",
    )
    # ---- environment (fast mode)
    generated_worlds: int = Field(
        16, ge=0, description="generated training offices (seeds 0..N-1) besides env1"
    )
    generated_area_m2: float = Field(300.0, ge=20, description="target area of those offices")
    env1_probability: float = Field(
        0.25, ge=0, le=1, description="chance an episode uses env1 (else a generated office)"
    )
    demonstrator: Literal[
        "nearest-boundary", "boundary-score", "boundary-gain", "rollout", "branch", "branch-model"
    ] = Field(
        "nearest-boundary",
        description="who demonstrates (imitation, warm-up decisions): the feasible "
        "point of L nearest by path, the one with the best explore_lite score (3 x path "
        "cost - size of the nearest frontier cluster; the boundary-score explorer's "
        "rule), the one with the best path cost - 0.1 x unknown area visible from it "
        "(m, m^2; the boundary-gain explorer's rule), or rollout: of boundary-gain's "
        "rollout_candidates best points, the one from which boundary-gain, rolled out "
        "in a copy of the env (the true world: a privileged teacher), drives the "
        "shortest path to rollout_done_completeness (ours, session 16), or branch: "
        "boundary-gain, except that a candidate within branch_radius_m of path whose "
        "unexplored region of the true world is a separate branch of at least "
        "branch_min_m2, not the largest, goes first (privileged; ours, session 24), or "
        "branch-model: the same with branch_model's learned test from the map in place of "
        "the true world (ours, session 25)",
    )
    branch_radius_m: float = Field(
        10.0,
        gt=0,
        description="branch demonstrator: path cost (m) within which a smaller branch goes "
        "first (session 25: 10 m / 8 m^2 is as short as session 24's 6 m / 4 m^2 on offices "
        "and 7 % shorter than the rule on env2)",
    )
    branch_min_m2: float = Field(
        8.0, ge=0, description="branch demonstrator: the smallest branch (m^2) that counts"
    )
    branch_model: str = Field(
        "",
        description="the learned branch test (maslam.decision.branch; ours, session 25) for "
        "the branch-model demonstrator and the ma-slam and boundary-gain explorers: "
        "'' (off) or a file of maslam train-branch (none is shipped: the test is worth "
        "about 2 % on generated offices and nothing measurable on env2, docs/decision-history.md); "
        "a candidate it marks within the model's radius goes first",
    )
    branch_threshold: float | None = Field(
        None,
        gt=0,
        lt=1,
        description="probability above which the branch model marks a candidate (None: "
        "the model's own, 0.5 as trained)",
    )
    rollout_candidates: int = Field(
        4, ge=1, description="rollout demonstrator: boundary-gain's best points it tries"
    )
    rollout_done_completeness: float = Field(
        0.93,
        gt=0,
        le=1,
        description="rollout demonstrator: a rollout ends at this completeness (the "
        "benchmark's 93 %), or when L is empty",
    )
    rollout_max_decisions: int = Field(
        200, ge=1, description="rollout demonstrator: decisions per rollout at most"
    )
    warmup_decisions: int = Field(
        0,
        ge=0,
        description="training: before each episode, a uniform 0..N decisions of the "
        "demonstrator, so that episodes also start in half-explored maps "
        "(a 40-decision episode from the start never reaches the end of a large world)",
    )
    bc_loss: Literal["mse", "snap"] = Field(
        "mse",
        description="behaviour cloning's action loss: squared error of the action towards "
        "the demonstrated point (mse), or the cross-entropy of the AOU's snap among the "
        "feasible points of L (snap, ours, session 11; robot action frame only): what "
        "counts is that the action lands nearer the demonstrated point than any other",
    )
    bc_snap_scale_m: float = Field(
        1.0,
        gt=0,
        description="snap loss: the softness of the snap, sigma in p_k ~ exp(-d_k^2 / "
        "sigma^2) with d_k the distance (m) of the action's point to candidate k",
    )
    bc_flips: bool = Field(
        False,
        description="behaviour cloning mirrors each episode at random along x and / or y "
        "every epoch (ours, session 11; the robot-centred window makes it a symmetry)",
    )
    bc_cost_temperature_m: float = Field(
        0.0,
        ge=0,
        description="candidate head, demonstrations of the rollout demonstrator: > 0 clones "
        "a soft target, p_k ~ exp(-(c_k - min c) / T) over the points it rolled out (c_k "
        "their rollout costs, m), instead of its argmin alone, so that a near-tie teaches "
        "little and a large saving much (ours, session 17); 0: the hard choice",
    )
    scan_every_m: float = Field(0.5, gt=0, description="fast-mode scan spacing along a path (m)")
    follow_checks: bool = Field(
        True,
        description="the env drives a path as the run loop does: in parts, re-planning when "
        "the latest scan blocks the path ahead (at most 3 times), retiring the target once "
        "no unknown cell is left within 1 m of it, then turning to face it, and a robot "
        "shut in by a narrowed door squeezes through with a 5 cm smaller footprint; false: "
        "straight to the end of the first plan, no squeeze (the game the shipped weights "
        "were trained in)",
    )
    look_around_m2: float = Field(
        0.0,
        ge=0,
        description="on arrival, after facing the boundary, the robot turns in place (at "
        "most twice) to the heading whose lidar field of view holds the most unknown area "
        "on the map, while that is at least this much (m^2) more than the current "
        "heading's (ours, session 26): the part of a view a 180-degree lidar gets for "
        "time, not path length. In the env and in the run loop (`maslam explore`), for "
        "every method. 0: off (2 m^2 shortened runs on generated offices by ~2 % for "
        "frontier and the rule alike, and not on env2-4; docs/decision-history.md)",
    )
    approach_m: float = Field(
        1.0, gt=0, description="AOU / env: a reachable cell within this of a target (m)"
    )
    robot_radius_m: float = Field(0.25, gt=0, description="planning footprint radius (m)")
    margin_m: float = Field(0.05, ge=0, description="planning safety margin (m)")
    unreachable_penalty: float = Field(
        0.0, ge=0, description="extra reward penalty for a waypoint the planner cannot reach"
    )
    eval_worlds: int = Field(
        4, ge=0, description="held-out generated offices for periodic evaluation"
    )
    eval_seed_offset: int = Field(
        10_000, ge=0, description="held-out offices use seeds offset + 0..eval_worlds-1"
    )

    @model_validator(mode="after")
    def _point_head_in_map_frame(self) -> DecisionConfig:
        if self.action_head == "point" and self.action_frame != "map":
            raise ValueError(
                "action_head 'point' chooses a cell of the structured map's window: it needs "
                f"action_frame 'map' (got {self.action_frame!r})"
            )
        if self.bc_cost_temperature_m > 0 and (
            self.demonstrator != "rollout" or self.action_head != "candidate"
        ):
            raise ValueError(
                "bc_cost_temperature_m > 0 clones the rollout demonstrator's costs into the "
                "candidate head: it needs demonstrator 'rollout' and action_head 'candidate' "
                f"(got {self.demonstrator!r}, {self.action_head!r})"
            )
        if self.demonstrator == "branch-model" and not self.branch_model:
            raise ValueError(
                "demonstrator 'branch-model' takes the learned branch test: set "
                "branch_model (a file of maslam train-branch)"
            )
        if self.bc_loss == "snap" and self.action_frame != "robot":
            raise ValueError(
                "bc_loss 'snap' compares distances in action units, which are metres / "
                f"action_radius_m only in action_frame 'robot' (got {self.action_frame!r})"
            )
        return self
