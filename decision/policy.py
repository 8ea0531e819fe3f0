"""The decision network: a spatial CNN over M' plus (a_{t-1}, A_{t-1}), then a 32-unit LSTM.

:class:`MapFeatures` is a stable-baselines3 features extractor for the env's Dict
observation (``map`` ``(3, F, G)``, ``prev_action`` ``(2,)``, ``completeness`` ``(1,)``):
three stride-2 3x3 convolutions (16, 32, 32 channels, ReLU) on the map, flattened and
projected to ``cnn_features`` units, concatenated with the previous action and the
completeness. sb3-contrib's ``RecurrentPPO`` (``MultiInputLstmPolicy``) puts the LSTM
(``lstm_hidden_size=32``, the paper's size) on top and the actor / critic heads after it.

With ``action_head="point"`` the actor reads its target off a heatmap over the
observation cells instead (:class:`PointLstmPolicy`): a full-resolution CNN over M' and
three channels computed from it without parameters (:func:`geodesic_channels`: the cells
the robot can reach over free space, their geodesic distance from the robot, and the
free cells next to unknown space) gives every cell an embedding and a logit; the LSTM
output adds a query, whose dot product with each embedding shifts that cell's logit. The
action's mean is the expected cell position under the softmax of the logits (the action
stays a point in ``[-1, 1]^2``, Gaussian exploration noise around it), and a
deterministic action is the most likely cell itself. A policy that has to hit one
boundary point among many 1-3 m apart chooses a cell this way, instead of regressing two
numbers that average near-ties.

With ``action_head="candidate"`` (ours, session 12; :class:`CandidateLstmPolicy`) the
observation also lists the feasible points of L (``candidates``, nearest first, see
:func:`maslam.decision.actions.candidate_table`) and the actor scores each of them from
the features of its cell in a full-resolution dilated CNN over M' and the geodesic
channels, plus its offset; the LSTM output adds a query. The action is the chosen point's
own (clipped) offset, so the AOU's snap keeps it: the policy ranks the points the AOU can
reach instead of aiming between them.

Importing this module imports torch; the rest of the package imports it lazily.
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from sb3_contrib.common.recurrent.policies import RecurrentMultiInputActorCriticPolicy
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn
from torch.nn import functional as F

from maslam.decision.actions import ROW_MATCH_TOL
from maslam.decision.config import DecisionConfig
from maslam.decision.errors import DecisionError

MAP_KEY = "map"
#: the candidate head's table of feasible points (:func:`maslam.decision.actions.candidate_table`)
CANDIDATES_KEY = "candidates"
EXTRA_KEYS = ("prev_action", "completeness")


class MapFeatures(BaseFeaturesExtractor):
    """CNN on ``obs["map"]`` + concat of ``prev_action`` and ``completeness``.

    Output size ``cnn_features + 3`` (+ ``2 * keypoints``). The map is read as is
    (float32 in [-1, 1]); no image normalisation.

    ``geodesic=True`` (``decision.geodesic_features``, ours) feeds the CNN M' and
    :func:`geodesic_channels` of it (which cells the robot reaches over free space, their
    path distance, the frontier cells): no new information, but the path costs that a
    demonstrator's choice turns on, which three stride-2 convolutions cannot compute.

    ``keypoints > 0`` adds a spatial-softmax branch (Levine et al. 2016) on the first
    convolution's output: ``keypoints`` 1x1-conv score maps, each turned into the
    expected (column, row) position under its softmax, in [-1, 1] like the map-frame
    action. A waypoint policy has to output positions; flattening the coarse last
    convolution keeps them only implicitly.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        cnn_features: int = 128,
        keypoints: int = 0,
        geodesic: bool = False,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict) or (
            MAP_KEY not in observation_space.spaces
        ):
            raise DecisionError("MapFeatures needs a Dict observation space with a 'map' entry")
        extra = sum(int(observation_space[k].shape[0]) for k in EXTRA_KEYS)
        super().__init__(observation_space, features_dim=cnn_features + extra + 2 * keypoints)
        self.geodesic = bool(geodesic)
        #: :func:`geodesic_channels` of the next batch, when a caller computed them once
        #: (behaviour cloning); used only when its batch size matches
        self.precomputed_geo: torch.Tensor | None = None
        c = int(observation_space[MAP_KEY].shape[0]) + (3 if self.geodesic else 0)
        self.cnn = nn.Sequential(
            nn.Conv2d(c, 16, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(16, 32, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, kernel_size=3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
        )
        with torch.no_grad():
            sample = torch.as_tensor(observation_space[MAP_KEY].sample()[None]).float()
            if self.geodesic:
                sample = torch.cat([sample, geodesic_channels(sample)], dim=1)
            n_flat = int(self.cnn(sample).shape[1])
        self.project = nn.Sequential(nn.Linear(n_flat, cnn_features), nn.ReLU())
        self.keypoints = int(keypoints)
        if self.keypoints > 0:
            self.kp_score = nn.Conv2d(16, self.keypoints, kernel_size=1)
            h, w = (int(v) for v in self.cnn[1](self.cnn[0](sample)).shape[2:])
            ys, xs = torch.meshgrid(
                torch.linspace(-1.0, 1.0, h), torch.linspace(-1.0, 1.0, w), indexing="ij"
            )
            self.register_buffer("kp_xy", torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=1))

    def geo_channels(self, x: torch.Tensor) -> torch.Tensor:
        """:func:`geodesic_channels` of M' ``x`` (``precomputed_geo`` when its batch size
        matches), without gradients (they have no parameters)."""
        geo = self.precomputed_geo
        if geo is not None and geo.shape[0] == x.shape[0]:
            return geo.float()
        with torch.no_grad():
            return geodesic_channels(x)

    def map_input(self, x: torch.Tensor) -> torch.Tensor:
        """The CNN's input: M' ``(B, 3, F, G)``, with ``geodesic`` its
        :meth:`geo_channels` appended (``(B, 6, F, G)``)."""
        return torch.cat([x, self.geo_channels(x)], dim=1) if self.geodesic else x

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        x = self.map_input(obs[MAP_KEY].float())
        h1 = self.cnn[1](self.cnn[0](x))
        z = self.project(self.cnn[2:](h1))
        parts = [z]
        if self.keypoints > 0:
            score = self.kp_score(h1).flatten(start_dim=2)  # (B, K, H*W)
            parts.append((torch.softmax(score, dim=2) @ self.kp_xy).flatten(start_dim=1))
        return torch.cat([*parts, *(obs[k].float() for k in EXTRA_KEYS)], dim=1)


_FAR = 1.0e4  # "no path" distance in cells


def geodesic_channels(m: torch.Tensor, iters: int | None = None) -> torch.Tensor:
    """Three parameter-free channels of M' ``(B, 3, F, G)`` -> ``(B, 3, F, G)``.

    0. ``reach``: 1 on the cells joined to the robot (M_p's cells) through free cells
       (M_d = 0), 8-connected; 0 elsewhere;
    1. ``dist``: their geodesic distance from the robot in cells (a diagonal step counts
       1) divided by ``F + G``; 1 where unreachable;
    2. ``frontier``: free cells with an unknown (M_d = -1) 8-neighbour.

    ``iters`` bounds the wavefront's steps (default ``F * G``, which always suffices; it
    stops as soon as nothing changes).
    """
    md, mp = m[:, 0:1], m[:, 2:3]
    free = md.abs() < 0.5
    unknown = md < -0.5
    start = mp > 0.5
    passable = free | start
    far = torch.full_like(md, _FAR)
    d = torch.where(start, torch.zeros_like(md), far)
    h, w = md.shape[2:]
    for _ in range(iters if iters is not None else h * w):
        step = -F.max_pool2d(-d, 3, stride=1, padding=1) + 1.0
        nd = torch.where(passable, torch.minimum(d, step), far)
        if torch.equal(nd, d):
            break
        d = nd
    reach = (d < _FAR).float()
    dist = torch.where(d < _FAR, d / float(h + w), torch.ones_like(d))
    near_unknown = F.max_pool2d(unknown.float(), 3, stride=1, padding=1) > 0.5
    frontier = (free & near_unknown).float()
    return torch.cat([reach, dist, frontier], dim=1)


class PointMapFeatures(MapFeatures):
    """:class:`MapFeatures` plus the point head's per-cell maps.

    ``forward`` returns the flat features (for the LSTMs, as the parent does) and keeps,
    for the actor's head of the same forward pass, ``self.cells``: the per-cell
    embeddings ``(B, point_channels, F*G)`` and logits ``(B, F*G)`` of a stride-1 CNN
    (dilations 1, 2, 4, 1: a 31-cell receptive field) over M' and
    :func:`geodesic_channels` (``precomputed_geo`` when a caller has set them for this
    batch: behaviour cloning computes them once per demonstrated state).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        cnn_features: int = 128,
        keypoints: int = 0,
        point_channels: int = 8,
    ) -> None:
        super().__init__(observation_space, cnn_features=cnn_features, keypoints=keypoints)
        c = int(observation_space[MAP_KEY].shape[0]) + 3
        k = int(point_channels)
        layers: list[nn.Module] = []
        for n, dil in enumerate((1, 2, 4, 1)):
            layers += [nn.Conv2d(c if n == 0 else k, k, 3, padding=dil, dilation=dil), nn.ReLU()]
        self.point_cnn = nn.Sequential(*layers)
        self.point_logit = nn.Conv2d(k, 1, 1)
        self.point_channels = k
        self.cells: tuple[torch.Tensor, torch.Tensor] | None = None

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        flat = super().forward(obs)
        x = obs[MAP_KEY].float()
        h = self.point_cnn(torch.cat([x, self.geo_channels(x)], dim=1))
        self.cells = (h.flatten(start_dim=2), self.point_logit(h).flatten(start_dim=1))
        return flat


#: the prior's logit for a point the rule's filters rule out: a mask that outweighs any
#: path difference in the table (paths are clipped to 500 m; at T = 1 m a logit of -20
#: lost to a 38 m detour on env2), yet finite, so that the cross-entropy stays finite
PRIOR_FILTER_LOGIT = -1000.0
#: a prior logit below this marks a masked-out point (cloning does not score choices of
#: such points)
PRIOR_MASKED_BELOW = PRIOR_FILTER_LOGIT / 2
#: the rule's minimum distance (boundary-gain's ``min_distance_m``), read from the
#: table's path column (a path is never shorter than the straight line)
PRIOR_MIN_PATH_M = 0.3


class CandidateMapFeatures(MapFeatures):
    """:class:`MapFeatures` plus the candidate head's per-candidate features.

    Needs the observation's ``candidates`` table (:func:`maslam.decision.actions.
    candidate_table`: the feasible points of L, nearest first, as unclipped actions with
    their observation cell). ``forward`` returns the flat features (for the LSTMs) and
    keeps, for the actor's head of the same forward pass, ``self.candidates``: the
    features of each listed point ``(B, K, candidate_channels + 4)`` (the embedding of
    its cell by a stride-1 CNN with dilations 1, 2, 4, 8, 1 -- a 33-cell receptive field
    -- over M' and :func:`geodesic_channels`, then its action ``ax, ay``, their norm and
    whether it lies outside the window; with the table's score columns also its path
    cost / 10 m and its view / 100 m^2), the valid rows ``(B, K)`` bool and the actions
    ``(B, K, 2)``.
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        cnn_features: int = 128,
        geodesic: bool = False,
        candidate_channels: int = 16,
        prior_temperature_m: float = 0.0,
        prior_min_view_m2: float = 0.0,
    ) -> None:
        if CANDIDATES_KEY not in observation_space.spaces:
            raise DecisionError(
                "the candidate head needs the observation's 'candidates' table "
                "(decision.action_head: candidate)"
            )
        super().__init__(observation_space, cnn_features=cnn_features, geodesic=geodesic)
        c = int(observation_space[MAP_KEY].shape[0]) + 3
        k = int(candidate_channels)
        layers: list[nn.Module] = []
        for n, dil in enumerate((1, 2, 4, 8, 1)):
            layers += [nn.Conv2d(c if n == 0 else k, k, 3, padding=dil, dilation=dil), nn.ReLU()]
        self.candidate_cnn = nn.Sequential(*layers)
        # with the score columns (decision.candidate_scores): path cost and view per point
        self.scores = int(observation_space[CANDIDATES_KEY].shape[1]) > 5
        self.candidate_dim = k + 4 + (2 if self.scores else 0)
        # the rule's prior (decision.candidate_prior_m): a fixed linear logit over the
        # path cost and the view, boundary-gain's -(path - 0.1 view) / T
        self.prior: nn.Linear | None = None
        if prior_temperature_m > 0:
            if not self.scores:
                raise DecisionError(
                    "the candidate prior needs the table's score columns "
                    "(decision.candidate_scores: true)"
                )
            # fixed (residual policy learning): cloning and PPO fit the rest of the head
            self.prior = nn.Linear(2, 1, bias=False).requires_grad_(False)
            # ... except its sharpness: a learned log-scale on the prior's logit (0 at
            # the start), so that cloning can sharpen the rule's softmax without
            # bending the residual to do it
            self.prior_log_scale = nn.Parameter(torch.zeros(()))
        self.prior_temperature_m = float(prior_temperature_m)
        # the rule's filters in the prior (PRIOR_FILTER_LOGIT for the points they rule
        # out): while a listed point lies PRIOR_MIN_PATH_M or more away, the nearer ones;
        # then, while one of those shows this much view (m^2), those that show less
        self.prior_min_view_m2 = float(prior_min_view_m2)
        self.init_prior()
        self.prior_logits: torch.Tensor | None = None
        self.prior_anchor: torch.Tensor | None = None
        self.candidates: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    def init_prior(self) -> None:
        """Set the prior's weights to the rule's trade (the policy calls this after
        sb3's orthogonal initialisation of every layer)."""
        if self.prior is None:
            return
        w = 10.0 / self.prior_temperature_m  # the columns are path / 10, view / 100
        with torch.no_grad():
            self.prior.weight.copy_(torch.tensor([[-w, w]]))
            self.prior_log_scale.zero_()

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        flat = super().forward(obs)
        x = obs[MAP_KEY].float()
        h = self.candidate_cnn(torch.cat([x, self.geo_channels(x)], dim=1)).flatten(start_dim=2)
        table = obs[CANDIDATES_KEY].float()  # (B, K, 5): ax, ay, cell, inside, valid
        idx = table[..., 2].long().clamp(0, h.shape[2] - 1)
        feat = torch.gather(h, 2, idx[:, None, :].expand(-1, h.shape[1], -1)).transpose(1, 2)
        xy = table[..., 0:2]
        cols = [xy[..., 0], xy[..., 1], xy.norm(dim=-1), 1.0 - table[..., 3]]
        if self.scores:  # path in units of 10 m, view in units of 100 m^2
            cols += [table[..., 5] / 10.0, table[..., 6] / 100.0]
        extra = torch.stack(cols, dim=-1)
        if self.prior is not None:
            rule = self.prior(extra[..., 4:6]).squeeze(-1)  # fixed weights: no gradient
            valid = table[..., 4] > 0.5
            keep = valid & (table[..., 5] >= PRIOR_MIN_PATH_M)
            keep = torch.where(keep.any(dim=1, keepdim=True), keep, valid)
            if self.prior_min_view_m2 > 0:
                big = keep & (table[..., 6] >= self.prior_min_view_m2)
                keep = torch.where(big.any(dim=1, keepdim=True), big, keep)
            mask = torch.where(valid & ~keep, PRIOR_FILTER_LOGIT, 0.0)
            # the rule at its initial sharpness: what a KL hold holds the policy to
            self.prior_anchor = (rule + mask).detach()
            self.prior_logits = rule * self.prior_log_scale.exp() + mask
        self.candidates = (torch.cat([feat, extra], dim=-1), table[..., 4] > 0.5, xy)
        return flat


class RowChoiceDistribution(Distribution):
    """A categorical choice among listed points, seen through a Box action.

    ``proba_distribution(logits (B, N), xy (B, N, 2))``: a sample draws row ``n`` with
    probability ``softmax(logits)[n]`` and returns its action ``xy[n]``; the mode is the
    argmax row's. The log-probability of an action is that of the rows whose action it
    is (within :data:`ROW_MATCH_TOL`; two rows clipped onto the same box point share
    it), so PPO's ratio is the categorical one while the env keeps its Box action
    space. The entropy is the categorical entropy over the rows; with a ``reference``
    (B, N) of logits passed to :meth:`proba_distribution` it is the entropy relative to
    that distribution, ``-KL(self || reference)`` (nats, <= 0), so that PPO's entropy
    bonus becomes a KL hold towards the reference.
    """

    def __init__(self) -> None:
        super().__init__()
        self.logits: torch.Tensor | None = None
        self.xy: torch.Tensor | None = None
        self.reference: torch.Tensor | None = None

    def proba_distribution_net(self, *args: Any, **kwargs: Any) -> Any:
        raise NotImplementedError("the row choice has no layer of its own")

    def proba_distribution(  # type: ignore[override]
        self, logits: torch.Tensor, xy: torch.Tensor, reference: torch.Tensor | None = None
    ) -> RowChoiceDistribution:
        self.logits = torch.log_softmax(logits, dim=1)
        self.xy = xy
        self.reference = None if reference is None else torch.log_softmax(reference, dim=1)
        self.distribution = torch.distributions.Categorical(logits=self.logits)
        return self

    def _pick(self, rows: torch.Tensor) -> torch.Tensor:
        assert self.xy is not None
        return self.xy[torch.arange(len(rows)), rows]

    def log_prob(self, actions: torch.Tensor) -> torch.Tensor:
        assert self.logits is not None and self.xy is not None
        same = (self.xy - actions[:, None, :].to(self.xy.dtype)).abs().amax(dim=2)
        match = same <= ROW_MATCH_TOL
        # an action no row gives (not sampled here): the nearest row's probability
        nearest = F.one_hot(same.argmin(dim=1), same.shape[1]).bool()
        match = torch.where(match.any(dim=1, keepdim=True), match, nearest)
        return torch.logsumexp(self.logits.masked_fill(~match, -torch.inf), dim=1)

    def entropy(self) -> torch.Tensor:
        if self.reference is None:
            return self.distribution.entropy()
        assert self.logits is not None
        p = self.logits.exp()
        # rows of zero probability (padding) add nothing, whatever their logits
        kl = torch.where(p > 0, p * (self.logits - self.reference), 0.0).sum(dim=1)
        return -kl

    def sample(self) -> torch.Tensor:
        return self._pick(self.distribution.sample())

    def mode(self) -> torch.Tensor:
        assert self.logits is not None
        return self._pick(self.logits.argmax(dim=1))

    def actions_from_params(self, *args: Any, deterministic: bool = False, **kw: Any) -> Any:
        self.proba_distribution(*args, **kw)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, *args: Any, **kw: Any) -> Any:
        actions = self.actions_from_params(*args, **kw)
        return actions, self.log_prob(actions)


class _ChoiceLstmPolicy(RecurrentMultiInputActorCriticPolicy):
    """A RecurrentPPO Dict-observation LSTM policy whose actor chooses among points.

    Subclasses give :meth:`choices`: logits over ``N`` points and the points' actions.
    The action's mean is the expected point under the softmax of the logits (Gaussian
    exploration noise around it, no gSDE, no squashing), and a deterministic action is
    the most likely point itself.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise DecisionError(
                f"{type(self).__name__} needs Gaussian actions (no gSDE, no squash)"
            )
        self.hard = False  # deterministic prediction: the argmax point
        # the argmax row / cell of the last deterministic prediction (B,), else None: a
        # chosen point outside the action box is clipped, and its clipped action may
        # lie nearer another point, so the explorer reads the choice from here
        self.last_choice: torch.Tensor | None = None
        # a subclass that samples its choice categorically sets this (decision.
        # candidate_sampling: categorical); None: Gaussian noise around the mean point
        self.row_choice: RowChoiceDistribution | None = None

    def _rebuild_optimizer(self) -> None:
        # the parent built its optimizer before the subclass's own layers existed
        self.optimizer = self.optimizer_class(
            self.parameters(), lr=self._lr0, **self.optimizer_kwargs
        )

    def _build(self, lr_schedule: Any) -> None:
        self._lr0 = float(lr_schedule(1))
        super()._build(lr_schedule)

    def choices(self, latent_pi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(logits (B, N), actions (B, N, 2) or (N, 2))`` for the actor latent of the
        features just extracted."""
        raise NotImplementedError

    def reference_logits(self) -> torch.Tensor | None:
        """Logits ``(B, N)`` of the distribution the entropy bonus is measured against
        for the features just extracted (categorical sampling only); ``None``: uniform."""
        return None

    def _get_action_dist_from_latent(self, latent_pi: torch.Tensor) -> Any:
        logits, xy = self.choices(latent_pi)
        if xy.dim() == 2:
            xy = xy.expand(logits.shape[0], -1, -1)
        if self.hard:
            pick = logits.argmax(dim=1)
            self.last_choice = pick.detach()
            mean = xy[torch.arange(len(logits)), pick]
        elif self.row_choice is not None:
            return self.row_choice.proba_distribution(logits, xy, self.reference_logits())
        else:
            mean = torch.einsum("bn,bnk->bk", torch.softmax(logits, dim=1), xy)
        return self.action_dist.proba_distribution(mean, self.log_std)

    def _predict(
        self,
        observation: torch.Tensor,
        lstm_states: tuple[torch.Tensor, torch.Tensor],
        episode_starts: torch.Tensor,
        deterministic: bool = False,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, ...]]:
        self.hard = bool(deterministic)
        self.last_choice = None
        try:
            return super()._predict(observation, lstm_states, episode_starts, deterministic)
        finally:
            self.hard = False


class PointLstmPolicy(_ChoiceLstmPolicy):
    """RecurrentPPO's Dict-observation LSTM policy with the point head (see the module).

    Needs :class:`PointMapFeatures` (shared by actor and critic) and a Gaussian action
    (no gSDE, no squashing: the expected cell position lies in ``[-1, 1]^2`` already).
    Behaviour cloning fits :meth:`cell_logits` to the demonstrated cells.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        fe = self.features_extractor
        if not isinstance(fe, PointMapFeatures) or not self.share_features_extractor:
            raise DecisionError("PointLstmPolicy needs a shared PointMapFeatures extractor")
        rows, cols = (int(v) for v in self.observation_space[MAP_KEY].shape[1:])
        self.map_shape = (rows, cols)
        self.query = nn.Linear(self.mlp_extractor.latent_dim_pi, fe.point_channels)
        nn.init.zeros_(self.query.weight)
        nn.init.zeros_(self.query.bias)
        ys, xs = torch.meshgrid(
            (torch.arange(rows, dtype=torch.float32) + 0.5) / rows * 2.0 - 1.0,
            (torch.arange(cols, dtype=torch.float32) + 0.5) / cols * 2.0 - 1.0,
            indexing="ij",
        )
        self.register_buffer("cell_xy", torch.stack([xs.reshape(-1), ys.reshape(-1)], dim=1))
        self._rebuild_optimizer()

    def cell_logits(self, latent_pi: torch.Tensor) -> torch.Tensor:
        """Per-cell logits ``(B, F*G)`` for the actor latent of the features just
        extracted."""
        cells = self.features_extractor.cells
        if cells is None or cells[1].shape[0] != latent_pi.shape[0]:
            raise DecisionError("point head: no cell maps for this batch (extract features first)")
        emb, base = cells
        q = self.query(latent_pi)
        return base + torch.einsum("bkn,bk->bn", emb, q) / float(emb.shape[1]) ** 0.5

    def choices(self, latent_pi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.cell_logits(latent_pi), self.cell_xy


#: logit of a padding row of the candidate table (never chosen while a point is listed)
_MASKED = -1.0e9


class CandidateLstmPolicy(_ChoiceLstmPolicy):
    """RecurrentPPO's Dict-observation LSTM policy with the candidate head.

    Each listed feasible point of L gets a score: an MLP (32 units) of its
    :class:`CandidateMapFeatures` (with the rule's prior, the prior's logit plus the
    MLP, whose output layer then starts at zero) plus the dot product of those features
    with a query from the LSTM output (zero at initialisation, so the LSTM starts as a
    no-op). The padding rows are masked out. The action is the chosen point's action
    clipped to the box, with no point listed the zero action; a deterministic
    prediction also records the chosen row (``last_choice``), at which the explorer
    aims, since a clipped action may lie nearer another point. Behaviour cloning fits
    :meth:`candidate_logits` to the demonstrator's choice by cross-entropy over the
    listed points. ``categorical=True`` (``decision.candidate_sampling: categorical``):
    a stochastic action is a listed row drawn from the softmax
    (:class:`RowChoiceDistribution`) instead of Gaussian noise around the expected point.
    """

    def __init__(
        self, *args: Any, categorical: bool = False, prior_entropy: bool = False, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        if categorical:
            self.row_choice = RowChoiceDistribution()
        fe = self.features_extractor
        if not isinstance(fe, CandidateMapFeatures) or not self.share_features_extractor:
            raise DecisionError("CandidateLstmPolicy needs a shared CandidateMapFeatures extractor")
        if prior_entropy and (fe.prior is None or not categorical):
            raise DecisionError(
                "entropy_reference: prior needs the rule's prior (candidate_prior_m > 0, "
                "candidate_scores) and candidate_sampling: categorical"
            )
        self.prior_entropy = bool(prior_entropy)
        d = fe.candidate_dim
        fe.init_prior()  # sb3 re-initialised it with the other layers
        self.score = nn.Sequential(nn.Linear(d, 32), nn.ReLU(), nn.Linear(32, 1))
        if fe.prior is not None:
            # a residual on the rule's prior starts at zero: the untrained policy is the
            # rule, and cloning or PPO only learn where to depart from it
            nn.init.zeros_(self.score[2].weight)
            nn.init.zeros_(self.score[2].bias)
        self.query = nn.Linear(self.mlp_extractor.latent_dim_pi, d)
        nn.init.zeros_(self.query.weight)
        nn.init.zeros_(self.query.bias)
        self._rebuild_optimizer()

    def candidate_logits(self, latent_pi: torch.Tensor) -> torch.Tensor:
        """Per-candidate logits ``(B, K)`` (padding rows ``-1e9``) for the actor latent of
        the features just extracted."""
        cands = self.features_extractor.candidates
        if cands is None or cands[0].shape[0] != latent_pi.shape[0]:
            raise DecisionError(
                "candidate head: no candidate features for this batch (extract features first)"
            )
        feat, valid, _ = cands
        s = self.score(feat).squeeze(-1)
        if self.features_extractor.prior is not None:
            s = s + self.features_extractor.prior_logits
        s = (
            s
            + torch.einsum("bkd,bd->bk", feat, self.query(latent_pi)) / float(feat.shape[2]) ** 0.5
        )
        return torch.where(valid, s, torch.full_like(s, _MASKED))

    def reference_logits(self) -> torch.Tensor | None:
        """With ``prior_entropy``: the rule's prior (its initial sharpness, filters
        included; padding rows masked), so PPO's entropy bonus is ``-KL(policy || rule)``."""
        fe = self.features_extractor
        if not self.prior_entropy or fe.prior_anchor is None or fe.candidates is None:
            return None
        valid = fe.candidates[1]
        return torch.where(valid, fe.prior_anchor, torch.full_like(fe.prior_anchor, _MASKED))

    def choices(self, latent_pi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = self.candidate_logits(latent_pi)
        _, valid, xy = self.features_extractor.candidates
        return logits, torch.where(valid[..., None], xy.clamp(-1.0, 1.0), torch.zeros_like(xy))


def policy_kwargs(cfg: DecisionConfig | None = None) -> dict[str, Any]:
    """``policy_kwargs`` for ``RecurrentPPO("MultiInputLstmPolicy", ...)``."""
    cfg = cfg if cfg is not None else DecisionConfig()
    if cfg.entropy_reference == "prior" and cfg.action_head != "candidate":
        raise DecisionError(
            "entropy_reference: prior needs action_head: candidate with the rule's prior"
        )
    if cfg.action_head in ("candidate", "point"):
        # the heads that choose among points: Gaussian noise around the expected point
        extractor: dict[str, Any] = (
            {
                "features_extractor_class": CandidateMapFeatures,
                "features_extractor_kwargs": {
                    "cnn_features": cfg.cnn_features,
                    "geodesic": cfg.geodesic_features,
                    "candidate_channels": cfg.candidate_channels,
                    # only when used, so that policies saved before the option still load
                    **(
                        {
                            "prior_temperature_m": cfg.candidate_prior_m,
                            "prior_min_view_m2": cfg.endgame_min_view_m2,
                        }
                        if cfg.candidate_prior_m > 0
                        else {}
                    ),
                },
            }
            if cfg.action_head == "candidate"
            else {
                "features_extractor_class": PointMapFeatures,
                "features_extractor_kwargs": {
                    "cnn_features": cfg.cnn_features,
                    "keypoints": cfg.keypoints,
                    "point_channels": cfg.point_channels,
                },
            }
        )
        return {
            **extractor,
            "lstm_hidden_size": cfg.lstm_hidden,
            "n_lstm_layers": 1,
            "shared_lstm": False,
            "enable_critic_lstm": True,
            "net_arch": {"pi": [64], "vf": [64]},
            "log_std_init": cfg.point_log_std,
            # only when used, so that policies saved before the option still load
            **(
                {"categorical": True}
                if cfg.action_head == "candidate" and cfg.candidate_sampling == "categorical"
                else {}
            ),
            **(
                {"prior_entropy": True}
                if cfg.action_head == "candidate" and cfg.entropy_reference == "prior"
                else {}
            ),
        }
    return {
        "features_extractor_class": MapFeatures,
        "features_extractor_kwargs": {
            "cnn_features": cfg.cnn_features,
            # only when used, so that policies saved before the options still load
            **({"keypoints": cfg.keypoints} if cfg.keypoints > 0 else {}),
            **({"geodesic": True} if cfg.geodesic_features else {}),
        },
        "lstm_hidden_size": cfg.lstm_hidden,
        "n_lstm_layers": 1,
        "shared_lstm": False,
        "enable_critic_lstm": True,
        "net_arch": {"pi": [64], "vf": [64]},
        **({"squash_output": True} if cfg.squash_actions else {}),
    }


def ppo_kwargs(cfg: DecisionConfig | None = None) -> dict[str, Any]:
    """RecurrentPPO hyper-parameters from the config (the paper's batch 32, gamma 0.99,
    learning rate 2.5e-4; the rest sb3-contrib's defaults unless configured)."""
    cfg = cfg if cfg is not None else DecisionConfig()
    return {
        "learning_rate": cfg.learning_rate,
        "n_steps": cfg.n_steps,
        "batch_size": cfg.batch_size,
        "n_epochs": cfg.n_epochs,
        "gamma": cfg.gamma,
        "gae_lambda": cfg.gae_lambda,
        "clip_range": cfg.clip_range,
        "ent_coef": cfg.ent_coef,
        "target_kl": cfg.target_kl,
        # sb3 squashes only with gSDE; the point head's mean is bounded by construction
        "use_sde": cfg.squash_actions and cfg.action_head == "mlp",
        "policy_kwargs": policy_kwargs(cfg),
    }


def make_model(env: Any, cfg: DecisionConfig | None = None, *, seed: int | None = 0) -> Any:
    """A fresh ``RecurrentPPO`` on ``env`` (CPU) with :func:`ppo_kwargs`."""
    from sb3_contrib import RecurrentPPO

    cfg = cfg if cfg is not None else DecisionConfig()
    torch.set_num_threads(cfg.torch_threads)
    policy = {"point": PointLstmPolicy, "candidate": CandidateLstmPolicy}.get(
        cfg.action_head, "MultiInputLstmPolicy"
    )
    return RecurrentPPO(policy, env, seed=seed, device="cpu", verbose=0, **ppo_kwargs(cfg))
