"""The settings of a PPO training run (:class:`TrainConfig`), apart from the training code
so that the single-robot and multi-robot env builders can read them without importing it."""

from __future__ import annotations

from dataclasses import dataclass, field

from baselines.ppo.curriculum import Curriculum
from baselines.ppo.extractor import EXTRACTORS, NeighbourExtractor
from baselines.ppo.features import FeatureConfig
from baselines.ppo.shaping import Shaping
from riskenv.checks import is_integer, is_number
from riskenv.envs import registry
from riskenv.scenarios import presets as scenarios


@dataclass(frozen=True)
class TrainConfig:
    """Settings of a training run; a checkpoint stores them all. The defaults are the
    shipped checkpoint's first stage, but for its seed (1); its second stage
    fine-tunes that with ``init`` (docs/learning.md gives both commands).

    scenarios: scenario names to train on; ``copies`` copies of each run side by side.
    eval_scenario: where the periodic evaluation runs (``None``: the first scenario).
    validate: the scenes of model selection; each evaluation runs ``eval_episodes`` on
        each, and the best checkpoint is the one whose worst success is highest
        (empty: ``eval_scenario`` alone).
    timesteps: total robot-steps (SB3's ``total_timesteps``; one per slot and step).
    seed: seeds PPO (torch, numpy) and, through ``VecEnv.seed``, every copy's stream.
    n_steps, batch_size, n_epochs, learning_rate, gamma, gae_lambda, clip_range,
    ent_coef, log_std_init, net_arch: PPO's hyperparameters (n_steps per slot;
        batch_size at most the rollout, n_steps × slots, and capped to it).
    anneal: decay the learning rate linearly to 0 over the run (else constant).
    normalize: ``VecNormalize`` the observations (statistics saved, loaded frozen).
    scale_reward: divide rewards by the running std of the discounted return
        (``VecNormalize``'s reward scaling; a collision costs 10 per step while the
        whole run to the goal earns about 18, and unscaled returns swamp the critic).
        Acting does not need it, so nothing is saved.
    collision_weight: the reward per step of contact while training (the
        environment's default is −10). Success needs every robot free of contact, but
        at −10 a robot that hurries and collides one time in ten earns more than one
        that takes its time, so training may raise the price.
    shaping: the training-only proximity term (:mod:`baselines.ppo.shaping`).
    eval_every / eval_episodes: steps between evaluations, episodes per evaluation.
    single_agent: train on ``riskenv/SingleRobotNav-v0`` (one ego robot, the others
        driven by ``others``, a registered policy) instead of every robot at once;
        ``others`` is unused otherwise.
    extractor: the features extractor under ``net_arch`` (:mod:`baselines.ppo.extractor`):
        ``"flat"`` (SB3's, the shipped checkpoint's) or the team-size-free
        ``"deepsets"`` / ``"attention"`` (which need at least one slot of each kind).
    width: the embeddings' width of those extractors (unused by ``"flat"``).
    init: a checkpoint directory whose network (and observation statistics) start the
        run instead of random weights, to fine-tune it; ``None``: from scratch. Its
        features, ``net_arch`` and ``normalize`` must match; the new checkpoint stores
        how the old one was trained.
    curriculum: train on its levels, narrowest first, widened as validation passes
        (:mod:`baselines.ppo.curriculum`) instead of on ``scenarios`` (which must then
        be left at its default); ``copies`` then counts copies of each scene of the
        widest level. ``None``: ``scenarios`` throughout.
    """

    scenarios: tuple[str, ...] = ("paper-3r2o",)
    eval_scenario: str | None = None
    validate: tuple[str, ...] = ()
    timesteps: int = 6_000_000
    seed: int = 0
    copies: int = 12
    n_steps: int = 128
    batch_size: int = 1152
    n_epochs: int = 10
    learning_rate: float = 3e-4
    anneal: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    log_std_init: float = -0.5
    net_arch: tuple[int, ...] = (128, 128)
    normalize: bool = False
    scale_reward: bool = True
    collision_weight: float = -10.0
    shaping: Shaping = field(default_factory=Shaping)
    eval_every: int = 250_000
    eval_episodes: int = 100
    single_agent: bool = False
    others: str = "rvo"
    features: FeatureConfig = field(default_factory=FeatureConfig)
    init: str | None = None
    extractor: str = "flat"
    width: int = 64
    curriculum: Curriculum | None = None

    def __post_init__(self) -> None:
        names = (self.scenarios,) if isinstance(self.scenarios, str) else tuple(self.scenarios)
        if not names:
            raise ValueError("give at least one scenario to train on")
        object.__setattr__(self, "validate", tuple(self.validate))
        every = (*names, *([self.eval_scenario] if self.eval_scenario else []), *self.validate)
        v_max = {name: scenarios.get(name).v_max for name in every}  # "unknown scenario …"
        if len(set(v_max.values())) > 1:
            raise ValueError(f"every scenario must share one v_max (one action box), got {v_max}")
        registry.load(self.others)  # "unknown policy 'x'; known policies: …"
        if not (is_number(self.collision_weight) and self.collision_weight <= 0):
            raise ValueError(
                f"collision_weight must be a number <= 0, got {self.collision_weight!r}"
            )
        object.__setattr__(self, "scenarios", names)
        object.__setattr__(self, "net_arch", tuple(self.net_arch))
        for key in ("timesteps", "copies", "n_steps", "batch_size", "n_epochs", "eval_every",
                    "eval_episodes"):  # fmt: skip
            value = getattr(self, key)
            if not (is_integer(value) and value >= 1):
                raise ValueError(f"{key} must be an integer >= 1, got {value!r}")
        if not (is_integer(self.seed) and self.seed >= 0):
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        for key in ("learning_rate", "gamma", "gae_lambda", "clip_range"):
            value = getattr(self, key)
            if not (is_number(value) and 0 < value <= 1):
                raise ValueError(f"{key} must be a number in (0, 1], got {value!r}")
        if not all(is_integer(n) and n >= 1 for n in self.net_arch) or not self.net_arch:
            raise ValueError(f"net_arch must be layer widths >= 1, got {self.net_arch!r}")
        if self.init is not None:
            object.__setattr__(self, "init", str(self.init))
        if not isinstance(self.features, FeatureConfig):
            raise ValueError(f"features must be a FeatureConfig, got {self.features!r}")
        if not (is_integer(self.width) and self.width >= 1):
            raise ValueError(f"width must be an integer >= 1, got {self.width!r}")
        if self.extractor not in EXTRACTORS:
            raise ValueError(f"extractor must be one of {EXTRACTORS}, got {self.extractor!r}")
        if self.extractor != "flat":  # the extractor's own checks, before any env is built
            f = self.features
            NeighbourExtractor(f.space(), f.nearest_obstacles, f.nearest_robots,
                               self.extractor, self.width)  # fmt: skip

        if self.curriculum is not None:
            if not isinstance(self.curriculum, Curriculum):
                raise ValueError(f"curriculum must be a Curriculum, got {self.curriculum!r}")
            if self.single_agent:
                raise ValueError("curriculum trains every robot at once: not with single_agent")
            self.curriculum.check(self.validation_scenes)

    @property
    def evaluated_on(self) -> str:
        """The (first) scenario of the periodic evaluation."""
        return self.validation_scenes[0]

    @property
    def validation_scenes(self) -> tuple[str, ...]:
        """The scenes every evaluation runs on: ``validate``, else the one of
        ``eval_scenario`` (or the first training scenario)."""
        return self.validate or (self.eval_scenario or self.scenarios[0],)
