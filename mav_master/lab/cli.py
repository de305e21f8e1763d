"""The lab's commands of ``mav-master``: ``train``, ``eval``, ``compare`` and ``export``.

Their parsers are built with every ``mav-master`` command's (mav_master/cli.py); each imports
torch, gymnasium or the simulator only when it runs.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path

from mav_common.cli import OBJECT_HELP, WIND_HELP, goal_ne_alt, number, whole, wind_ne
from mav_common.errors import UserError
from mav_master.config import MasterConfig
from mav_master.lab.learner_config import (
    DEFAULT_LEARNER,
    LEARNER_NAMES,
    SCENARIO_NAMES,
    LearnerConfig,
)
from mav_master.lab.study_plan import DEFAULT_PLAN, load_plan
from mav_master.lab.variants import VARIANTS
from mav_master.policy.policy_choice import DEFAULT, load_policy


def _variants(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(
            f"expected distinct names from {', '.join(VARIANTS)}, got {text!r}"
        )
    return names


def _scenario_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scenario",
        choices=SCENARIO_NAMES,
        default="wide",
        help="wide: goals 5-35 m at any bearing (default); paper: §III's one goal 30 m ahead, "
        "the state from home",
    )


def _randomize_argument(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--randomize",
        action="store_true",
        help=f"draw each episode's wind, object, tether and GPS noise from its seed, as "
        f"learner.toml's [randomize] gives them{what}",
    )


def _learner_config(args: argparse.Namespace) -> LearnerConfig:
    """The learner file's config for ``--scenario``, its worlds drawn with ``--randomize``."""
    from mav_master.lab.learner_config import load_learner

    learner_config = load_learner(args.config).with_scenario(args.scenario)
    if args.randomize:
        if args.scenario == "paper":
            raise UserError("--randomize: the paper's scenario flies world.toml's world")
        learner_config = learner_config.randomized()
    return learner_config


def add_commands(sub: argparse._SubParsersAction) -> None:
    tr = sub.add_parser("train", help="learn the master's policy with Double DQN")
    tr.add_argument("--config", type=Path, default=DEFAULT_LEARNER, help="learner TOML file")
    tr.add_argument("--episodes", type=whole(1), default=None, help="default: the config's")
    tr.add_argument("--seed", type=whole(0, 2**31 - 1), default=0)
    tr.add_argument("--out", type=Path, default=Path("runs/train"), help="output folder")
    tr.add_argument("--resume", action="store_true", help="continue from --out's checkpoint")
    tr.add_argument(
        "--learner",
        choices=LEARNER_NAMES,
        default="master",
        help="master (the paper's), or two separate agents seeing their own 7-D state "
        "(independent) or the whole 14-D state (independent-shared)",
    )
    tr.add_argument(
        "--workers",
        type=whole(1, 64),
        default=1,
        help="env processes flying each round's episodes at once (up to ddqn.round_episodes "
        "of them); the run is the same on any number",
    )
    _randomize_argument(tr, "")
    _scenario_argument(tr)

    ev = sub.add_parser("eval", help="a policy over seeded episodes of the scenario")
    ev.add_argument("--policy", default=DEFAULT, help="'default', 'scripted' or a policy file")
    ev.add_argument("--episodes", type=whole(1), default=50)
    ev.add_argument("--seed", type=whole(0, 2**31 - 1), default=0)
    ev.add_argument(
        "--goal",
        type=goal_ne_alt,
        default=None,
        help="N,E[,ALT]: one goal (default: the scenario's)",
    )
    ev.add_argument("--config", type=Path, default=DEFAULT_LEARNER, help="learner TOML file")
    ev.add_argument(
        "--world", type=Path, default=None, help="world TOML file (default: the bundled one)"
    )
    ev.add_argument("--wind", type=wind_ne, default=None, metavar="N,E", help=WIND_HELP)
    ev.add_argument(
        "--object-kg", type=number(0.0, 5.0, low_open=True), default=None, help=OBJECT_HELP
    )
    _randomize_argument(ev, ", and show success by condition")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument(
        "--plot",
        type=Path,
        default=None,
        metavar="FILE",
        help="draw a polar success map (PNG); with --randomize, success by condition beside it "
        "(FILE-conditions.png)",
    )
    _scenario_argument(ev)

    cmp_ = sub.add_parser(
        "compare",
        help="train named learners and ablations on several seeds; compare them",
        description="Train each variant on the same scenario, budget and seeds, evaluate each "
        "run greedily on held-out seeds, and summarise with 95 % confidence intervals. "
        "Re-run with the same --work folder to read finished runs back (evaluated again if "
        "--eval-episodes changed) and resume the others. "
        "Variants: " + "; ".join(f"{v.name}: {v.what}" for v in VARIANTS.values()) + ".",
    )
    cmp_.add_argument(
        "--variants",
        type=_variants,
        default=list(VARIANTS),
        metavar="A,B,...",
        help="default: all of them",
    )
    cmp_.add_argument("--seeds", type=whole(1, 1000), default=5, help="training seeds per variant")
    cmp_.add_argument("--first-seed", type=whole(0, 10**6), default=0, help="seeds from this one")
    cmp_.add_argument(
        "--eval-episodes", type=whole(1), default=100, help="greedy episodes per run (held out)"
    )
    cmp_.add_argument("--out", type=Path, default=Path("docs/results"), help="figures and summary")
    cmp_.add_argument("--work", type=Path, default=Path("runs/compare"), help="training runs")
    cmp_.add_argument("--config", type=Path, default=DEFAULT_LEARNER, help="learner TOML file")
    cmp_.add_argument("--workers", type=whole(1, 64), default=2, help="runs at once (local)")
    cmp_.add_argument(
        "--ray",
        default=None,
        metavar="ADDRESS",
        help="run each training as a Ray task of one CPU: 'local' starts Ray on this machine, "
        "an address (host:port) joins a cluster started with 'ray start --head'",
    )
    cmp_.add_argument(
        "--episodes", type=whole(1), default=None, help="per run (default: the config's)"
    )

    st = sub.add_parser(
        "study",
        help="the convergence study: every run of its plan, resumable, then its report",
        description="Train each run of the study's plan (params/study.toml) whose file is not "
        "yet in --dir, --workers at once under --nice, writing each run's curves and held-out "
        "evaluation there as it finishes; then decide each contrast by the plan's rule. Run "
        "again to go on where it stopped: a finished run is never trained twice. "
        "--report-only makes the report from the files alone.",
    )
    st.add_argument("--plan", type=Path, default=DEFAULT_PLAN, help="study TOML file")
    st.add_argument("--config", type=Path, default=DEFAULT_LEARNER, help="learner TOML file")
    st.add_argument(
        "--dir", type=Path, default=Path("docs/results/study"), help="the finished runs' files"
    )
    st.add_argument(
        "--work", type=Path, default=Path("runs/study"), help="runs in training (checkpoints)"
    )
    st.add_argument(
        "--out",
        type=Path,
        default=Path("docs/results"),
        help="the report: study.json, study-table.md, study-curves.png",
    )
    st.add_argument("--workers", type=whole(1, 64), default=2, help="runs at once")
    st.add_argument(
        "--nice",
        type=whole(0, 19),
        default=19,
        help="the niceness the study trains at, if higher than its own (default 19: other "
        "work keeps the cores)",
    )
    st.add_argument("--report-only", action="store_true", help="train nothing; report")

    exp = sub.add_parser(
        "export", help="write a trained policy's flight form (.npz, no torch) from its .pt"
    )
    exp.add_argument("policy", type=Path, metavar="POLICY.pt")
    exp.add_argument("--out", type=Path, default=None, help="the .npz (default: beside it)")

    for name, run in (
        ("train", _train),
        ("eval", _eval),
        ("compare", _compare),
        ("study", _study),
        ("export", _export),
    ):
        sub.choices[name].set_defaults(run=run)


def _train(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.lab.train import train

    learner_config = _learner_config(args)
    episodes = args.episodes if args.episodes is not None else learner_config.train.episodes
    result = train(
        learner_config,
        args.out,
        episodes,
        args.seed,
        args.learner,
        args.resume,
        workers=args.workers,
    )
    last = result.history[-1] if result.history else {}
    print(
        f"trained {result.episodes} episodes; moving success {last.get('moving_success', 0):.0%}"
        f"; policy {args.out / 'policy.pt'} (its flight form policy.npz), "
        f"log {args.out / 'log.csv'}, "
        f"curve {args.out / 'rewards.png'}"
    )
    return 0


def _eval(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.lab.evaluate import band_edges_m, evaluate

    learner_config = _learner_config(args)
    goal = config.mission.goal_ned_m(args.goal) if args.goal is not None else None
    policy = load_policy(args.policy, learner_config.scenario.frame)
    if args.plot is not None:
        try:  # before the episodes are flown: a plot that cannot be written stops nothing late
            args.plot.touch()
        except OSError as exc:
            raise UserError(f"cannot write the plot {args.plot}: {exc.strerror}") from None
    from flightsim.config.world_config import load_world, with_overrides

    world = load_world(*([args.world] if args.world else []))
    world = with_overrides(world, args.wind, args.object_kg)
    report = evaluate(
        policy, args.episodes, args.seed, learner_config, not args.json, goal, world=world
    )
    conditions_png = args.plot.with_name(f"{args.plot.stem}-conditions.png") if args.plot else None
    if args.plot is not None:
        from mav_master.lab.eval_plot import plot_conditions, plot_success_map

        plot_success_map(report, band_edges_m(learner_config), args.plot)
        if args.randomize:
            plot_conditions(report, conditions_png)
    if args.json:
        print(json.dumps(report))
        return 0
    print(
        f"policy {report['policy']} over {args.episodes} episodes of the {args.scenario} "
        f"scenario (seed {args.seed}):"
    )
    for key in (
        "success_rate",
        "mean_time_to_goal_s",
        "path_efficiency",
        "mean_truth_miss_m",
        "peak_swing_m",
        "drops",
        "collisions",
        "outcomes",
        "false_alarms",
        "oracle_success_rate",
        "oracle_mean_time_to_goal_s",
        "time_vs_oracle",
    ):
        if key in report:
            value = report[key]
            print(
                f"  {key:27s} {value:.3f}" if isinstance(value, float) else f"  {key:27s} {value}"
            )
    for title, rows, name in (
        ("by Table I distance band", report["by_band"], "band"),
        (
            "by bearing from the start heading (45° sectors, + right)",
            report["by_sector"],
            "sector_deg",
        ),
    ):
        print(f"{title}:")
        print(f"  {'':10s} {'episodes':>8s} {'success':>8s} {'time s':>7s} {'path eff':>8s}")
        for row in rows:
            label = f"{row[name]:+.0f} deg" if name == "sector_deg" else row[name]
            print(
                f"  {label:10s} {row['episodes']:8d} {row['success_rate']:8.0%} "
                f"{row['mean_time_to_goal_s']:7.1f} {row['path_efficiency']:8.3f}"
            )
    _print_conditions(report)
    if args.plot is not None:
        print(f"success map: {args.plot}")
        if args.randomize:
            print(f"success by condition: {conditions_png}")
    return 0


def _print_conditions(report: dict[str, object]) -> None:
    """The by-condition tables of drawn worlds, the oracle's success beside each row."""
    from mav_master.lab.eval_plot import CONDITION_TABLES

    for key, title in CONDITION_TABLES.items():
        if not report.get(key):
            continue
        print(f"by {title}:")
        print(f"  {'':10s} {'episodes':>8s} {'success':>8s} {'oracle':>7s} {'time s':>7s}")
        for row in report[key]:
            oracle = row.get("oracle_success_rate")
            oracle_text = f"{oracle:7.0%}" if oracle is not None else f"{'-':>7s}"
            print(
                f"  {row['condition']:10s} {row['episodes']:8d} {row['success_rate']:8.0%} "
                f"{oracle_text} {row['mean_time_to_goal_s']:7.1f}"
            )


def _compare(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.lab.learner_config import load_learner

    learner_config = load_learner(args.config)
    if args.episodes is not None:
        learner_config = dataclasses.replace(
            learner_config, train=dataclasses.replace(learner_config.train, episodes=args.episodes)
        )
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))
    where = f"Ray ({args.ray})" if args.ray else f"{args.workers} local workers"
    print(
        f"training {len(seeds)} seeds x {len(args.variants)} variants x "
        f"{learner_config.train.episodes} episodes on {where}; runs in {args.work}",
        flush=True,
    )
    from mav_master.lab.compare import compare

    summary = compare(
        learner_config,
        args.variants,
        seeds,
        args.out,
        args.work,
        args.eval_episodes,
        args.workers,
        args.ray,
    )
    for name, s in summary["variants"].items():
        mean, half = s["eval_success_mean_ci95"]
        print(
            f"  {name:18s} reached 80 % in {s['reached']}/{len(seeds)} seeds "
            f"(episodes {s['episodes_to_80']}); held-out success {mean:.0%} +- {half:.0%}"
        )
    print(f"  wall time {summary['wall_s'] / 60:.1f} min")
    print(f"wrote {args.out / 'summary.json'} and {args.out / 'learning_curves.png'}")
    return 0


def _study(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.lab.learner_config import load_learner
    from mav_master.lab.study import report, run_study

    plan = load_plan(args.plan)
    learner_config = load_learner(args.config)
    if not args.report_only:
        os.nice(max(0, args.nice - os.nice(0)))  # higher only: lowering it needs root
        for _ in run_study(plan, learner_config, args.dir, args.work, args.workers):
            report(plan, learner_config, args.dir, args.out)
    summary = report(plan, learner_config, args.dir, args.out)
    print(f"study: {summary['runs']} of {summary['of']} runs in {args.dir}")
    for c in summary["contrasts"]:
        for key, row in c["measures"].items():
            print(f"  {c['first']} - {c['second']}: {key}: {row['decision']}")
    print(
        f"wrote {args.out / 'study.json'}, {args.out / 'study-table.md'} and "
        f"{args.out / 'study-curves.png'}"
    )
    return 0


def _export(args: argparse.Namespace, config: MasterConfig) -> int:
    from mav_master.lab.export import export_policy

    out = export_policy(args.policy, args.out)
    print(f"wrote {out}: the flight form of {args.policy}")
    return 0
