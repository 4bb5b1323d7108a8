"""Experiment configuration: YAML -> frozen dataclasses, with errors naming the bad key.

The same field names are used in YAML, in code and in zarr attributes. Defaults are the
paper's main experiment (``config/config.yaml`` writes them all out).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from depi.sampler import SamplerSettings


@dataclass(frozen=True)
class ModelConfig:
    name: str = "lorenz96"
    D: int = 20
    bounds: dict[str, tuple[float, float]] | None = None  # per parameter name


@dataclass(frozen=True)
class TwinConfig:
    params: dict[str, float] = field(default_factory=lambda: {"f": 8.17})
    dt: float = 0.05
    m: int = 80
    m_pred: int = 40
    spinup_steps: int = 2000
    sigma: float = 0.353
    observed: tuple[int, ...] = (0, 3, 5, 8, 10, 13, 15, 18)
    obs_stride: int = 2
    obs_until: int | None = None  # last n with observations (default: m)
    seed: int = 2026


@dataclass(frozen=True)
class ActionConfig:
    Rm: float = 8.0
    Rf: float = 100.0
    measurement: str = "gaussian"


@dataclass(frozen=True)
class RunConfig:
    record_sweeps: int = 1_200_000
    chunks: int = 4
    chains: int = 4
    seed: int = 1


@dataclass(frozen=True)
class FiguresConfig:
    components: tuple[int, ...] | str = (0, 19)  # or "all"


@dataclass(frozen=True)
class RecordingConfig:
    """Rerun recordings of the evolving paths (see depi.recording)."""

    enabled: bool = True
    path_every: int = 1000  # sweeps between path snapshots
    moments_every: int = 50_000  # recorded sweeps between running mean/RMS refreshes

    def __post_init__(self):
        if not isinstance(self.enabled, bool):
            raise ValueError(f"enabled: must be true or false, got {self.enabled!r}")
        for name in ("path_every", "moments_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {v!r}")


@dataclass(frozen=True)
class LandscapeConfig:
    """The action landscape (the paper's Figure 1): relaxations from random starts."""

    observed_sets: dict[str, tuple[int, ...]] = field(default_factory=lambda: {
        "6": (0, 3, 7, 10, 13, 17), "8": (0, 3, 5, 8, 10, 13, 15, 18), "10": (0, 2, 4, 6, 8, 10, 12, 14, 16, 18)})
    Rm: float = 50.0
    Rf: tuple[float, ...] = (100.0, 500.0)
    starts: int = 100
    batches: int = 10
    method: str = "flow"
    gtol: float = 1e-3
    seed: int = 7
    action_atol: float = 0.01  # final actions closer than this are one minimum

    def __post_init__(self):
        if self.method not in ("flow", "lbfgs"):
            raise ValueError(f"method: must be 'flow' or 'lbfgs', got {self.method!r}")
        if not (isinstance(self.starts, int) and isinstance(self.batches, int) and 1 <= self.batches <= self.starts):
            raise ValueError(f"batches: need 1 <= batches <= starts, got {self.batches} and {self.starts}")


@dataclass(frozen=True)
class SeedsConfig:
    """The seed ensemble (``mode: seeds``): twin data sets ``first .. first + count - 1``
    (twin.seed replaced; different truth and noise) through the same experiment."""

    count: int = 10
    first: int = 1
    reached_rmse: float = 0.5  # a seed is reached when its unobserved RMSE is below this

    def __post_init__(self):
        for name in ("count", "first"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if name == "count" else 0):
                raise ValueError(f"{name}: must be an integer >= {1 if name == 'count' else 0}, got {v!r}")
        if not self.reached_rmse > 0:
            raise ValueError(f"reached_rmse: must be positive, got {self.reached_rmse!r}")

    @property
    def ids(self) -> list[int]:
        return list(range(self.first, self.first + self.count))


@dataclass(frozen=True)
class ExperimentConfig:
    experiment: str = "paper"
    mode: str = "sampling"  # or "landscape"
    compare_with: str | None = None  # an experiment whose RK4 forecast to compare with
    model: ModelConfig = field(default_factory=ModelConfig)
    twin: TwinConfig = field(default_factory=TwinConfig)
    action: ActionConfig = field(default_factory=ActionConfig)
    sampler: SamplerSettings = field(default_factory=SamplerSettings)
    run: RunConfig = field(default_factory=RunConfig)
    figures: FiguresConfig = field(default_factory=FiguresConfig)
    recording: RecordingConfig = field(default_factory=RecordingConfig)
    landscape: LandscapeConfig = field(default_factory=LandscapeConfig)
    seeds: SeedsConfig = field(default_factory=SeedsConfig)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {list(MODES)}, got {self.mode!r}")
        if self.run.chunks < 1 or self.run.chains < 1 or self.run.record_sweeps < 1:
            raise ValueError(f"run: chunks, chains and record_sweeps must be >= 1, got {self.run}")

    @property
    def total_sweeps(self) -> int:
        return self.sampler.burnin_sweeps + self.run.record_sweeps

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def for_seed(self, seed: int) -> ExperimentConfig:
        """This experiment on twin data set ``seed`` (the seed ensemble's members)."""
        return dataclasses.replace(self, twin=dataclasses.replace(self.twin, seed=int(seed)))


MODES = ("sampling", "landscape", "seeds")


_SECTIONS = {
    "model": ModelConfig,
    "twin": TwinConfig,
    "action": ActionConfig,
    "sampler": SamplerSettings,
    "run": RunConfig,
    "figures": FiguresConfig,
    "recording": RecordingConfig,
    "landscape": LandscapeConfig,
    "seeds": SeedsConfig,
}


def _build(cls, data, where: str):
    if not isinstance(data, dict):
        raise ValueError(f"{where}: must be a mapping, got {data!r}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{where}.{unknown[0]}: unknown key (known: {sorted(known)})")
    values = {}
    for name, value in data.items():
        default = known[name].default
        if isinstance(default, bool) or default is None or isinstance(default, (dict, tuple)):
            values[name] = tuple(value) if isinstance(value, list) else value
            continue
        if isinstance(default, int) and not isinstance(value, int):
            raise ValueError(f"{where}.{name}: must be an integer, got {value!r}")
        if isinstance(default, float) and not isinstance(value, (int, float)):
            raise ValueError(f"{where}.{name}: must be a number, got {value!r}")
        if isinstance(default, str) and not isinstance(value, str):
            raise ValueError(f"{where}.{name}: must be a string, got {value!r}")
        values[name] = float(value) if isinstance(default, float) else value
    try:
        return cls(**values)
    except ValueError as exc:
        raise ValueError(f"{where}.{exc}") from None


def from_dict(data: dict) -> ExperimentConfig:
    """Build a config; missing keys take the paper's defaults, unknown keys are errors."""
    if not isinstance(data, dict):
        raise ValueError(f"config: must be a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - {"experiment", "mode", "compare_with", *_SECTIONS})
    if unknown:
        raise ValueError(f"{unknown[0]}: unknown top-level key (known: experiment, mode, compare_with, "
                         f"{', '.join(_SECTIONS)})")  # fmt: skip
    sections = {name: _build(cls, data.get(name, {}) or {}, name) for name, cls in _SECTIONS.items()}
    experiment = data.get("experiment", "paper")
    if not isinstance(experiment, str) or not experiment or "/" in experiment:
        raise ValueError(f"experiment: must be a non-empty name without '/', got {experiment!r}")
    return ExperimentConfig(experiment=experiment, mode=data.get("mode", "sampling"),
                            compare_with=data.get("compare_with"), **sections)  # fmt: skip


def load(path: str | Path) -> ExperimentConfig:
    with open(path) as fh:
        return from_dict(yaml.safe_load(fh) or {})
