"""The study's profiles: the leaderboard's demo and the thesis's three experiments, registered with
``vilc-bench`` as the catalog :data:`CATALOG` (the ``vilc_tasks.profiles`` entry point ``study``).

"quick" is the smoke run of ``make demo``: every registered task x the four baselines and
``tuned`` (a small search), SAC, PILCO and MPVIC at budgets of a few hundred steps (each applicable where it
applies), DEVILC on FallingObject and Push, 2 seeds x 3 evaluation episodes. A group runs several
profiles, each into its own folder: ``reference`` and ``thesis`` hold the thesis's three
experiments (ch. 9, 10, 11) at budgets these machines carry and at the thesis's own.

Every profile here reports with the study's own tables and claims (:data:`~vilc_tasks.study.report.REPORT`).
"""
from __future__ import annotations

from typing import Any, Dict, Mapping, Tuple

from vilc_tasks.agents.mpvic import PRESETS as PLANNER_PRESETS
from vilc_tasks.bench.profiles import Catalog, FineTune, Profile, Variant
from vilc_tasks.envs import registered_task_ids
from vilc_tasks.study.report import REPORT

#: every registered task (each task and controller variant registers itself with its spec)
BASELINE_TASKS: Tuple[str, ...] = registered_task_ids()
BASELINE_AGENTS: Tuple[str, ...] = ("compliant", "stiff", "force_scheduled", "adaptive")
#: learning agents of the quick profile, with budgets (env steps) and settings sized for minutes
QUICK_LEARNERS: Tuple[str, ...] = ("sac", "pilco", "mpvic", "devilc")
QUICK_BUDGETS: Dict[str, int] = {"sac": 300, "pilco": 300, "mpvic": 300, "devilc": 150}
QUICK_AGENT_KWARGS: Dict[str, Dict[str, Any]] = {
    "sac": {"learning_starts": 100, "eval_freq": 0},
    "pilco": {"lbfgs_iterations": 15, "gp_iterations": 50, "max_points": 150},
    "mpvic": {"preset": "fast"},
    "pets": {"iterations": 5, "population": 100, "elites": 20, "particles": 5},
    "devilc": {"cma_max_iter": 30, "search_evals": 1500},
    # the reference constant from a small search: 7 candidates x 1 training episode
    "tuned": {"grid": 5, "refine": 2, "refine_axis": 0, "search_episodes": 1},
}
#: DEVILC runs on its thesis tasks (ch. 10: falling object, push)
DEVILC_TASKS = {"devilc": ("vilc/FallingObject-v0", "vilc/Push-v0")}
#: MPVIC learns its impedance model once per seed on CartesianCompliance's training mode
#: (thesis Alg. 6: a new random push and goal offset at every control step) and is reused on
#: every task; its model pairs each transition with the push and goal that acted during it
#: (those the observation ending the step senses)
TRANSFER = dict(transfer_source="vilc/CartesianCompliance-v0", transfer_agents=("mpvic",),
                transfer_env_kwargs={"force_profile": "train"})
TRANSFER_TASKS: Tuple[str, ...] = ("vilc/CartesianCompliance-v0", "vilc/FallingObject-v0", "vilc/Push-v0")
#: the thesis's budgets (ch. 11 prose: SAC 500 000, PETS / MPVIC 100 000 steps; ch. 9: PILCO
#: a handful of episodes; ch. 10: DEVILC about 12 episodes of FallingObject)
THESIS_BUDGETS: Dict[str, int] = {"sac": 500_000, "pets": 100_000, "mpvic": 100_000, "pilco": 750, "devilc": 360}


PROFILES: Dict[str, Profile] = {
    "quick": Profile(
        name="quick",
        description="smoke leaderboard: every task x (4 baselines, tuned + SAC, PILCO, MPVIC at a few hundred "
                    "steps; DEVILC on FallingObject and Push) x 2 seeds x 3 episodes",
        tasks=BASELINE_TASKS,
        agents=BASELINE_AGENTS + ("tuned",) + QUICK_LEARNERS,
        seeds=(0, 1),
        eval_episodes=3,
        train_budget=2_000,
        agent_budgets=QUICK_BUDGETS,
        agent_kwargs=QUICK_AGENT_KWARGS,
        agent_tasks=DEVILC_TASKS,
        report=REPORT,
        **TRANSFER,
    ),
    "transfer": Profile(
        name="transfer",
        description="thesis table 11.2 in small: MPVIC learnt on CartesianCompliance (300 steps) vs PETS and SAC "
                    "trained on each task (1000 steps), 2 seeds x 3 episodes",
        tasks=TRANSFER_TASKS,
        agents=("stiff", "force_scheduled", "mpvic", "pets", "sac"),
        seeds=(0, 1),
        eval_episodes=3,
        train_budget=1_000,
        agent_budgets={"mpvic": 300},
        # SAC evaluates during training so that the report can read off the samples it needs
        agent_kwargs={**QUICK_AGENT_KWARGS, "sac": {"learning_starts": 100, "eval_freq": 200, "n_eval_episodes": 2}},
        report=REPORT,
        **TRANSFER,
    ),
    "parity": Profile(
        name="parity",
        description="cross-simulator parity: every task x the fixed-stiffness and adaptive baselines on robosuite "
                    "and ManiSkill, 1 seed x 2 episodes, each metric side by side",
        tasks=BASELINE_TASKS,
        agents=BASELINE_AGENTS,
        seeds=(0,),
        eval_episodes=2,
        train_budget=0,
        backends=("robosuite", "maniskill"),
        report=REPORT,
    ),
    "full": Profile(
        name="full",
        description="reported leaderboard: 8 task variants x 4 baselines x 5 seeds x 20 episodes (thesis: 20 trials)",
        tasks=BASELINE_TASKS,
        agents=BASELINE_AGENTS,
        seeds=(0, 1, 2, 3, 4),
        eval_episodes=20,
        # The thesis's PETS / MPVIC budget (ch. 11); the baselines use none of it.
        train_budget=100_000,
        report=REPORT,
    ),
}


# -- the thesis's three experiments (ch. 9, 10, 11), as profile groups ------------------
CH9_TASKS: Tuple[str, ...] = ("vilc/SweepForceTracking-v0", "vilc/SweepForceTracking-HFMC-v0")
CH10_TASKS: Tuple[str, ...] = ("vilc/FallingObject-v0", "vilc/Push-v0", "vilc/WaterFilling-v0",
                               "vilc/WaterPouring-v0")
#: ch. 11's tasks: a = CartesianCompliance (evaluation pushes), b = FallingObject in its ch. 11
#: form (four objects, one every 2 s), c = Push; DrawerOpening joins as d
CH11_TASKS: Tuple[str, ...] = ("vilc/CartesianCompliance-v0", "vilc/FallingObject-v0", "vilc/Push-v0",
                               "vilc/DrawerOpening-v0")
CH11_ENV: Dict[str, Dict[str, Any]] = {"vilc/FallingObject-v0": {"variant": "sequence"}}
#: ch. 10's Push draws its cube's mass from U(0.5, 1.0) kg (ch. 11's, the task's default: U(0.5, 3.0))
CH10_ENV: Dict[str, Dict[str, Any]] = {"vilc/Push-v0": {"mass_range": (0.5, 1.0)}}
FIXED_BASELINES: Tuple[str, ...] = ("compliant", "stiff", "force_scheduled")
#: the two ends of every score of ch. 10 and 11: the constant tuned on training episodes (the
#: reference) and the privileged oracle, which optimises each of its evaluation episodes in
#: hindsight with ``ORACLE_REPLAYS`` replays, on the first ``ORACLE_EPISODES`` of every seed
BOUNDS: Tuple[str, ...] = ("tuned", "oracle")
ORACLE_EPISODES = 3
ORACLE_REPLAYS = 120
#: ch. 9: hand-set gains (the controller's own adaptive law) against PILCO's, held per episode
#: ("pilco") or chosen from the state at every step ("pilco-feedback"); 15 episodes, of which
#: PILCO's defaults make 2 random and 13 learnt (the thesis: 14 learning iterations)
CH9_VARIANTS = {"pilco-feedback": Variant("pilco", {"param_mode": "step"}, {"param_mode": "step"})}
#: ch. 9's phase 1 establishes contact (the tip starts on the surface, ``approach_gap=0``): from
#: the tasks' default 5 mm gap HFMC's force loop needs 0.38 s of free-space travel (VIC-force
#: 0.10 s), each sample scoring (3 N)^2, so its whole-episode force MSE is 0.82 N^2 there and
#: 0.23 N^2 from the surface (thesis 0.28; VIC-force 0.29 and 0.22, thesis 0.26)
CH9_ENV = {task: {"approach_gap": 0.0} for task in CH9_TASKS}
CH9_KWARGS = {"pilco": {"budget_unit": "episodes"}}
#: ch. 11: MPVIC's model learnt on task a's training mode (random pushes U(-20, 20) N and goal
#: offsets U(-10, 10) cm, redrawn every control step: see TRANSFER); SAC and PETS learnt on task a itself
#: through CommonStiffness, run on b-d with no retraining, then fine-tuned on each
CH11_TRANSFER = dict(
    transfer_source="vilc/CartesianCompliance-v0", transfer_agents=("mpvic", "sac", "pets"),
    transfer_env_kwargs=TRANSFER["transfer_env_kwargs"], common_agents=("sac", "pets"),
    source_env_kwargs={"sac": {}, "pets": {}},
)


def _chapters(prefix: str, budgets: Mapping[str, int], seeds9: Tuple[int, ...], seeds11: Tuple[int, ...],
              finetune: Mapping[str, FineTune], kwargs11: Mapping[str, Mapping[str, Any]],
              note: str) -> Dict[str, Profile]:
    """The three experiments' profiles ``<prefix>-ch9`` / ``-ch10`` / ``-ch11`` at ``budgets``."""
    return {
        f"{prefix}-ch9": Profile(
            name=f"{prefix}-ch9", description=f"ch. 9 force tracking: hand-set vs PILCO gains, VIC-force and HFMC, "
                                              f"{len(seeds9)} seeds x 20 trials ({note})",
            tasks=CH9_TASKS, agents=("adaptive", "pilco", "pilco-feedback"), seeds=seeds9, eval_episodes=20,
            train_budget=0, agent_budgets={"pilco": budgets["pilco"], "pilco-feedback": budgets["pilco"]},
            agent_kwargs=CH9_KWARGS, variants=CH9_VARIANTS, env_kwargs=CH9_ENV, report=REPORT),
        f"{prefix}-ch10": Profile(
            name=f"{prefix}-ch10", description=f"ch. 10 DEVILC (10 learnt episodes) vs fixed stiffness on its four "
                                               f"tasks, {len(seeds9)} seeds x 20 trials ({note})",
            tasks=CH10_TASKS, agents=FIXED_BASELINES + BOUNDS + ("devilc",), seeds=seeds9, eval_episodes=20,
            env_kwargs=CH10_ENV,
            train_budget=0, agent_budgets={"devilc": budgets["devilc"]},
            agent_kwargs={"devilc": {"budget_unit": "episodes"}, "oracle": {"max_evals": ORACLE_REPLAYS}},
            agent_eval_episodes={"oracle": ORACLE_EPISODES}, report=REPORT),
        f"{prefix}-ch11": Profile(
            name=f"{prefix}-ch11", description=f"ch. 11 MPVIC vs SAC and PETS on tasks a-d: performance, transfer "
                                               f"and fine-tuning, {len(seeds11)} seeds x 20 trials ({note})",
            tasks=CH11_TASKS, agents=FIXED_BASELINES + BOUNDS + ("mpvic", "sac", "pets") + tuple(finetune),
            seeds=seeds11, eval_episodes=20, train_budget=0, env_kwargs=CH11_ENV,
            agent_budgets={a: budgets[a] for a in ("mpvic", "sac", "pets")},
            agent_kwargs={**kwargs11, "oracle": {"max_evals": ORACLE_REPLAYS}},
            agent_eval_episodes={"oracle": ORACLE_EPISODES},
            finetune=finetune, checkpoints=True, report=REPORT, **CH11_TRANSFER),
    }


#: budgets that fit these machines. PILCO and DEVILC as the thesis; ch. 11 at 5 seeds, MPVIC and
#: PETS at equal budgets (the thesis gives both 100 000 samples): 20 000 each, with the fast
#: planner, SAC 100k on task a; fine-tuning up to 20k (PETS) and 50k (SAC) per task, both
#: evaluated on one grid (every 5 000 samples) on 10 episodes per point. MPVIC's exploration
#: scores every member on every member's trajectory (the disagreement, eq. 11.1): about 5x the
#: work of a control step, so its source model is the longest entry. MPVIC and PETS refit their
#: model once its data has grown by 10% (``refit_growth``; the thesis refits after every
#: episode): over 20k samples that fits about 10x the final data in all instead of about 100x
REFERENCE_REFIT_GROWTH = 0.1
#: evaluation grid of both fine-tunings (env steps) and episodes per point of their curves
REFERENCE_FINETUNE_EVERY, REFERENCE_CURVE_EPISODES = 5_000, 10
REFERENCE = _chapters(
    "reference", {"pilco": 15, "devilc": 12, "mpvic": 20_000, "pets": 20_000, "sac": 100_000}, (0, 1, 2, 3, 4),
    (0, 1, 2, 3, 4),
    {"sac-finetune": FineTune("sac", 50_000, REFERENCE_FINETUNE_EVERY, REFERENCE_CURVE_EPISODES),
     "pets-finetune": FineTune("pets", 20_000, REFERENCE_FINETUNE_EVERY, REFERENCE_CURVE_EPISODES)},
    {"mpvic": {"preset": "fast", "refit_growth": REFERENCE_REFIT_GROWTH},
     "pets": {**PLANNER_PRESETS["fast"], "refit_growth": REFERENCE_REFIT_GROWTH}, "sac": {"eval_freq": 0}},
    "reference budgets")
#: the thesis's budgets (SAC 500k, PETS and MPVIC 100k, 20 trials), thesis planner settings
THESIS = _chapters(
    "thesis", {"pilco": 15, "devilc": 12, "mpvic": 100_000, "pets": 100_000, "sac": 500_000}, (0, 1, 2, 3, 4),
    (0, 1, 2, 3, 4),
    {"sac-finetune": FineTune("sac", 500_000, 50_000), "pets-finetune": FineTune("pets", 100_000, 10_000)},
    {"sac": {"eval_freq": 0}}, "the thesis's budgets")
PROFILES.update(REFERENCE)
PROFILES.update(THESIS)
#: a group runs its profiles one after another, each into its own subfolder of the output
#: folder; ``leaderboard/<group>/`` by default
GROUPS: Dict[str, Tuple[str, ...]] = {"reference": tuple(REFERENCE), "thesis": tuple(THESIS)}


#: what ``vilc-bench`` finds of the study (pyproject.toml: ``[project.entry-points."vilc_tasks.profiles"]``)
CATALOG = Catalog(PROFILES, GROUPS)


__all__ = ["BASELINE_AGENTS", "BASELINE_TASKS", "CATALOG", "GROUPS", "PROFILES", "REFERENCE", "THESIS"]
