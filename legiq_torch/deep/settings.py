"""What ``legiq dqn`` runs, checked without torch: :class:`DQNRunArgs` (what is run) and
:class:`DQNConfig` (the agents' hyperparameters), with the names their checks accept.

The command (:mod:`legiq_torch.cli.dqn_command`) has one flag per field of each; every check here is
made before torch loads, so a bad flag answers in one line in a fraction of a second. The trainings
(:mod:`legiq_torch.deep.training`, :mod:`legiq_torch.deep.run`) import the names from here.

Examples:
    >>> DQNRunArgs(quick=True).resolved().sizes
    (3,)
    >>> DQNRunArgs(seeds=1)
    Traceback (most recent call last):
    ValueError: seeds: expected an integer >= 2, got 1
    >>> DQNConfig(gamma=-1.0)
    Traceback (most recent call last):
    ValueError: gamma: expected a finite number in [0, 1], got -1.0
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

from legiq_torch.core.config import LearnerConfig, paper_config
from legiq_torch.core.layout_files import check_grids
from legiq_torch.core.options import check_integer, check_real
from legiq_torch.deep.arms import Arm, run_arms
from legiq_torch.envs.feature_encodings import FEATURE_ENCODINGS

# The DQN agents (:data:`~legiq_torch.deep.training.AGENT_BUILDERS` builds each); the first is the
# baseline the others are compared with, the arms are config variants of ARMS_AGENT.
DQN, LEGIBLE_DQN, POTENTIAL_DQN = "dqn", "legible_dqn", "potential_dqn"
AGENTS = (DQN, LEGIBLE_DQN, POTENTIAL_DQN)
ARMS_AGENT = LEGIBLE_DQN
OTHER_AGENTS = tuple(a for a in AGENTS if a != ARMS_AGENT)
LOSS_FUNCTIONS = ("l2", "l1", "smooth_l1")  # TorchRL's distance_loss (deep.losses)
DISTANCE_SOURCES = ("tables", "network")  # where legible DQN's legibility distances come from (deep.network_distances)


def check_choice(name: str, value: object, choices: tuple[str, ...]) -> None:
    """Raises a one-line ``ValueError`` unless ``value`` is one of ``choices``."""
    if value not in choices:
        raise ValueError(f"{name}: expected one of {', '.join(choices)}, got {value!r}")


@dataclass(frozen=True)
class DQNConfig:
    """The DQN agents' hyperparameters (the tabular schedule, episodes and
    step limit come from the :class:`~legiq_torch.core.config.LearnerConfig`)."""

    hidden: tuple[int, ...] = (64, 64)  # widths of the Q-network's hidden layers
    learning_rate: float = 1e-3  # Adam's step size
    gamma: float = 0.85  # discount factor of the TD target (the paper's)
    batch_size: int = 32  # transitions per gradient step and network, sampled uniformly from its buffer
    buffer_size: int = 5_000  # replay buffer capacity per network, in transitions
    steps_per_batch: int = 4  # env steps per collector batch (times the grids)
    updates_per_batch: int = 1  # gradient steps after each collector batch
    learning_starts: int = 256  # transitions in the buffer before the first gradient step
    target_update: float = 0.98  # SoftUpdate's eps: target <- eps * target + (1 - eps) * online
    double_dqn: bool = False  # next action from the online network, its value from the target
    loss_function: str = "smooth_l1"  # TorchRL distance_loss: l2, l1 or smooth_l1
    eps_init: float = 1.0  # the baseline's EGreedyModule: epsilon at frame 0
    eps_end: float = 0.05  # the baseline's epsilon after annealing
    anneal_frames: int = 3000  # frames over which the baseline's epsilon anneals linearly
    distances: str = "tables"  # legible DQN's legibility distances: the agent's tables, or the network's own
    features: str = FEATURE_ENCODINGS[0]  # what the networks read (CellFeatures' encoding): with the one-hot cell or not

    def __post_init__(self) -> None:
        if not self.hidden or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in self.hidden):
            raise ValueError(f"hidden: expected one or more layer widths >= 1, got {self.hidden!r}")
        check_real("learning_rate", self.learning_rate, 0.0, low_open=True)
        check_real("gamma", self.gamma, 0.0, 1.0)
        for name in ("batch_size", "buffer_size", "steps_per_batch", "anneal_frames"):
            check_integer(name, getattr(self, name), minimum=1)
        check_integer("updates_per_batch", self.updates_per_batch, minimum=0)
        check_integer("learning_starts", self.learning_starts, minimum=0)
        check_real("target_update", self.target_update, 0.0, 1.0, low_open=True)
        check_real("eps_init", self.eps_init, 0.0, 1.0)
        check_real("eps_end", self.eps_end, 0.0, 1.0)
        check_choice("distances", self.distances, DISTANCE_SOURCES)
        check_choice("features", self.features, FEATURE_ENCODINGS)
        check_choice("loss_function", self.loss_function, LOSS_FUNCTIONS)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class DQNRunArgs:
    """What the DQN run covers (the agents' hyperparameters are a :class:`DQNConfig`)."""

    tasks: tuple[str, ...] = ("classic", "behind", "between")  # the paper's tasks to train on
    sizes: tuple[int, ...] = (9, 15)  # grid sides N; step limits (and episodes, unless set) from paper_config
    seeds: int = 12  # independent runs per arm and task (seeds 0 .. seeds-1, the same in every arm)
    episodes: tuple[int, ...] = (200, 100)  # episodes per run at each size (one value: every size); 0: paper_config's
    max_frames: int = 0  # env steps per run at most (0: no limit beyond the episodes' step limits)
    legibility_weight: float = 1.0  # beta of the 2x2's shaped arms: the policy score log softmax(Q/tau) + beta log L
    q_temperature: float = 1.0  # tau of every arm's exploit score
    pareto_weights: tuple[float, ...] = (0.0, 0.1, 0.3, 1.0, 3.0, 10.0)  # betas of the Pareto sweep (policy score, least-legible), DQN and tabular; (): none
    paper_arm: bool = True  # also train the paper's algorithm (exploit_score paper, beta 1), the Pareto figure's point
    agents: tuple[str, ...] = ()  # other DQN agents at their own defaults beside the arms (dqn, potential_dqn)
    arms_per_training: int = 5  # arms batched in one training (0: every arm of a size in one)
    tabular_runs: int = 150  # runs per task of each tabular comparator cell run here (0: no tabular cells)
    pareto_runs: int = 100  # runs per task of the tabular Pareto sweep at each beta (0: none)
    tabular_reference: str = "reports/results.json"  # the experiment's results, read where its episodes match
    out: str = "reports/dqn"  # output folder of results.json, DQN.md and the figures
    bench: str = "reports/BENCH.md"  # where the run's frames/s section goes ("": nowhere; --quick: nowhere)
    quick: bool = False  # the smoke run: classic 3, 3 seeds, 20 episodes, betas 0, 1, 3, few tabular runs (seconds)
    progress: bool = True  # show a progress bar over the trainings
    workers: int = 0  # trainings at once, each in a single-threaded worker process; 0: one per core (at most 4); 1: here
    ablation: bool = True  # the trained / random / zero network ablation (deep.dqn_sections)
    large_grids: bool = True  # DQN and legible DQN at N = 25 and 51 on coordinate features (deep.large_grids)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.agents) - set(OTHER_AGENTS))
        if unknown:
            raise ValueError(f"agents: expected some of {', '.join(OTHER_AGENTS)} (legible DQN runs as the arms), "
                             f"got {', '.join(self.agents)}")
        check_integer("seeds", self.seeds, minimum=2)
        for name in ("max_frames", "arms_per_training", "tabular_runs", "pareto_runs", "workers"):
            check_integer(name, getattr(self, name), minimum=0)
        check_grids(self.tasks, self.sizes)
        if len(self.episodes) not in (1, len(self.sizes)):
            raise ValueError(f"episodes: expected one value or one per size ({len(self.sizes)}), got {self.episodes}")
        for value in self.episodes:
            check_integer("episodes", value, minimum=0)
        if len(set(self.pareto_weights)) < len(self.pareto_weights):
            raise ValueError(f"pareto_weights: expected each beta once, got {self.pareto_weights}")
        for arm in self.arms():  # checks beta > 0 for the shaped arms, and every arm's options
            arm.config(LearnerConfig(q_temperature=self.q_temperature))

    def resolved(self) -> "DQNRunArgs":
        """The args with ``quick``'s overrides applied."""
        if not self.quick:
            return self
        return replace(self, tasks=("classic",), sizes=(3,), seeds=3, episodes=(20,), bench="",
                       tabular_runs=min(self.tabular_runs, 20), pareto_runs=min(self.pareto_runs, 10),
                       pareto_weights=tuple(b for b in self.pareto_weights if b in (0.0, 1.0, 3.0)))

    def arms(self) -> list[Arm]:
        """Every arm of the run, each once (:func:`~legiq_torch.deep.arms.run_arms`)."""
        return run_arms(self.legibility_weight, self.pareto_weights, self.paper_arm)

    def trainings(self) -> list[tuple[int, str, tuple[Arm, ...]]]:
        """Every training of the run as ``(size, agent, arms)`` (no arms: the agent's own config), the largest
        size first: the arms of each size in batches of ``arms_per_training`` (0: all in one), then each
        other agent."""
        arms = tuple(self.arms())
        per = self.arms_per_training or len(arms)
        found = []
        for size in sorted(self.sizes, reverse=True):
            found += [(size, ARMS_AGENT, arms[i : i + per]) for i in range(0, len(arms), per)]
            found += [(size, agent, ()) for agent in self.agents]
        return found

    def episodes_at(self, size: int) -> int:
        """The episodes of a run at ``size``."""
        episodes = self.episodes[0] if len(self.episodes) == 1 else self.episodes[self.sizes.index(size)]
        return episodes or paper_config("modified", size).episodes

    def config(self, size: int) -> LearnerConfig:
        """The learner config at ``size`` that every arm varies: the modified algorithm's epsilon schedule, the
        run's episodes and ``tau``."""
        return paper_config("modified", size).replace(episodes=self.episodes_at(size), q_temperature=self.q_temperature)
