"""The ``evac2d`` command.

Subcommands: ``run`` (the demo: the default policy on the default scenario),
``evaluate``, ``compare``, ``maps`` (``list``, ``show``, ``generate``), ``render``,
``plot``, ``train`` (SB3 or RLlib recipes; ``--ray`` runs several as Ray tasks), ``experiments``
(``paper``), ``bench``, ``validate`` (exit status 1 when a validation case fails).
Wrong arguments and bad input end with a one-line error, not a traceback.

Which errors are bad input: argparse's own (wrong options, and the argument
types here: seeds >= 0, non-empty names, output suffixes, fps in range), and
what a command raises as :class:`~evac2d.errors.InputError` (scenarios,
recipes, policies, output paths), :class:`~evac2d.maps.MapError`, or an
``OSError`` about a named file. Output paths are checked before the work
starts, and nothing is left under an output's name (nor a hidden partial file)
when a command fails, is interrupted (Ctrl-C) or terminated (``SIGTERM``).
Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import warnings
from pathlib import Path
from typing import Any

from evac2d.config import ConfigError, ScenarioConfig, resolve_scenario
from evac2d.errors import InputError, user_error_message

DEFAULT_VIDEO = "out/demo.mp4"
POLICY_SPECS = ("'guide', 'shepherd' or the path of a saved SB3 model (.zip) or of an RLlib run's NAME.rllib, "
                "NAME.run or checkpoint folder")


def default_policy() -> str:
    """The shipped grid policy when present, else the scripted guide."""
    from evac2d.shipped import shipped_policy_path

    path = shipped_policy_path("paper_baseline_dqn")
    return str(path) if path is not None else "guide"


def _parse_value(text: str) -> Any:
    import tomllib

    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def scenario_from_args(args: argparse.Namespace) -> ScenarioConfig:
    """The scenario named by ``--scenario``, ``--map`` and ``--set key=value`` options."""
    config = resolve_scenario(args.scenario)
    changes: dict[str, Any] = {}
    origin: dict[str, tuple[bool, str]] = {}  # key -> (set key by key, the first option that set it)
    if getattr(args, "map", None) is not None:
        changes["map"], origin["map"] = args.map, (False, f"--map {args.map}")
    for item in getattr(args, "set", None) or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        table, dotted, sub = key.partition(".")
        by_keys, option = origin.get(table, (bool(dotted), ""))
        if by_keys != bool(dotted):
            what = "a key of it" if by_keys else f"it to {changes[table]!r}"
            raise ConfigError(f"--set {item}: {option} set {what} already; valid: the keys of {table!r} one by one "
                              f"({table}.KEY=VALUE), or the whole table once ({table}={{KEY = VALUE, ...}})")
        if dotted:
            changes.setdefault(table, {})[sub] = _parse_value(value)
            origin.setdefault(table, (True, f"--set {item}"))
        else:
            changes[key] = _parse_value(value)
            origin[table] = (False, f"--set {item}")
    if getattr(args, "max_cycles", None):
        changes["max_cycles"] = args.max_cycles
    return ScenarioConfig.from_dict(changes, base=config) if changes else config


def _add_scenario_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scenario", default=None,
                        type=_non_empty("a preset name, a scenario .toml file or a .map file"),
                        help="preset name (baseline, two_exits, random_exit, layout_1, ...), scenario TOML file "
                             "or .map file (the default scenario on that map)")
    parser.add_argument("--map", default=None, type=_non_empty("a built-in map name or a path to a .map file"),
                        help="built-in map name or path to a .map file")
    parser.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override a scenario field, e.g. --set n_humans=20 --set rewards.goal=0.5")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}")
    return value


def _non_empty(valid: str):  # type: ignore[no-untyped-def]
    """An argument type refusing an empty value (an unset shell variable), which would else mean the default."""
    def check(text: str) -> str:
        if text.strip() == "":
            raise argparse.ArgumentTypeError(f"is empty (an unset shell variable?); valid: {valid}")
        return text

    check.__name__ = "name"
    return check


def _fps(text: str) -> float:
    from evac2d.viz.video import FPS_RANGE, check_fps

    try:
        return check_fps(float(text))
    except ValueError:
        low, high = FPS_RANGE
        raise argparse.ArgumentTypeError(f"must be a number in [{low:g}, {high:g}] (frames per second), "
                                         f"got {text!r}") from None


def _output_arg(*suffixes: str):  # type: ignore[no-untyped-def]
    """An output file argument: not empty, ending in one of ``suffixes`` (any suffix when none)."""
    def check(text: str) -> str:
        if text.strip() == "":
            raise argparse.ArgumentTypeError("is empty (an unset shell variable?); valid: a file path"
                                             + (f" ending in {' or '.join(suffixes)}" if suffixes else ""))
        if suffixes and Path(text).suffix.lower() not in suffixes:
            raise argparse.ArgumentTypeError(f"must be a file name ending in {' or '.join(suffixes)}, got {text!r}")
        return text

    check.__name__ = "path"
    return check


def _check_outputs(*paths: str | None) -> None:
    """Refuse, before any work, output files that cannot be written (see :func:`evac2d.atomic.check_output_path`)."""
    from evac2d.atomic import check_output_path

    for path in paths:
        if path is not None:
            check_output_path(path)


def _checked_policy(spec: str, config: ScenarioConfig, modes: list[str]):  # type: ignore[no-untyped-def]
    """Load a policy and check it against the observation space of every mode, before any episode runs."""
    policy = _load_policy(spec)
    _check_policy_fits(policy, config, modes)
    return policy


def _load_policy(spec: str):  # type: ignore[no-untyped-def]
    """:func:`evac2d.eval.policies.load_policy`, then one torch thread for it (:func:`_one_torch_thread`)."""
    from evac2d.eval.policies import load_policy

    policy = load_policy(spec)
    _one_torch_thread()
    return policy


def _one_torch_thread() -> None:
    """Learned policies act on one observation at a time: one torch thread is faster for that than several.

    Torch's default (a thread per core) makes every small forward pass wait on
    the other threads, and two evaluations side by side on this 2-core
    machine then spend most of their time in that contention (1.3 ms per
    linear layer measured, against 0.1 ms with one thread).
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


CARD_ONLY_FIELDS = ("claim_memory", "shepherd_claims", "relative_distances")
"""Observation settings a ``local`` vector's length does not tell; a policy's card (``recipe.scenario``) does."""


def _card_settings(spec: str) -> dict[str, Any]:
    """The :data:`CARD_ONLY_FIELDS` of the card beside a policy file (``NAME.json``): on or off; {} without a card."""
    card = Path(spec).with_suffix(".json")
    try:
        scenario = json.loads(card.read_text(encoding="utf-8"))["recipe"]["scenario"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    if not isinstance(scenario, dict):
        return {}
    return {key: scenario.get(key) is True for key in CARD_ONLY_FIELDS}


def _policy_and_scenario(spec: str, config: ScenarioConfig, modes: list[str],
                         args: argparse.Namespace) -> tuple[Any, ScenarioConfig]:
    """Load a policy, give the scenario the observation kind the policy was trained on, and check.

    Unless ``--set observation=...`` names a kind, a learned policy whose
    observations are ``local`` vectors of the scenario's window runs with
    ``observation = "local"`` (and ``compass``, ``exit_view`` and ``claim`` as
    the vector's length says, ``claim_memory``, ``shepherd_claims`` and
    ``relative_distances`` on or off as the policy's card says, also against
    the scenario, unless ``--set`` names them), and one trained on the ``paper_ego`` grid
    (values up to :data:`~evac2d.envs.observations.EGO`) with
    ``"paper_ego"``; every other policy runs with the scenario as given.
    """
    from evac2d.envs.observations import EGO, local_layout

    policy = _load_policy(spec)
    space = getattr(getattr(policy, "model", None), "observation_space", None)
    named = any(item.partition("=")[0].strip() == "observation" for item in (getattr(args, "set", None) or []))
    chosen: dict[str, Any] = {}
    if space is not None and not named:
        layout = local_layout(space.shape[0]) if len(space.shape) == 1 else None
        if layout is not None and layout.window == config.window:
            chosen = {"observation": "local", **layout._asdict()}
            named_keys = {item.partition("=")[0].strip() for item in (getattr(args, "set", None) or [])}
            chosen.update((k, v) for k, v in _card_settings(spec).items() if k not in named_keys)
        elif len(space.shape) == 2 and float(space.high.max()) == EGO:
            chosen = {"observation": "paper_ego"}
    if any(getattr(config, key) != value for key, value in chosen.items()):
        config = ScenarioConfig.from_dict(chosen, base=config)
    _check_policy_fits(policy, config, modes)
    return policy, config


def _check_policy_fits(policy: Any, config: ScenarioConfig, modes: list[str]) -> None:
    check = getattr(policy, "check_observation_space", None)  # learned policies know their space
    if check is None:
        return
    from evac2d.errors import PolicyError
    from evac2d.eval.evaluate import make_eval_env

    for mode in modes:
        env = make_eval_env(config, mode)
        try:
            check(env.observation_space(env.possible_agents[0]))
        except ValueError as error:  # the documented mismatch of observation spaces
            if isinstance(error, InputError):
                raise
            raise PolicyError(f"{mode} mode: {error}") from error
        finally:
            env.close()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``evac2d`` command."""
    parser = argparse.ArgumentParser(
        prog="evac2d",
        description="Robot-guided evacuation with multi-agent reinforcement learning, grid and physics modes.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="the demo: the paper's DQN beside the evacuation guides, and a video")
    run.add_argument("--episodes", type=_positive_int, default=100, help="episodes to evaluate (default 100)")
    run.add_argument("--seed", type=_non_negative_int, default=0, help="seed of the first episode")
    run.add_argument("--video", type=_output_arg(".mp4", ".gif"), default=DEFAULT_VIDEO,
                     help=f"video of the first episode (default {DEFAULT_VIDEO})")
    run.add_argument("--no-video", action="store_true", help="skip the video")

    ev = sub.add_parser("evaluate", help="evaluate a policy or the scripted guide over N episodes")
    ev.add_argument("--policy", default=None, type=_non_empty(POLICY_SPECS),
                    help=f"{POLICY_SPECS} (default: shipped policy)")
    _add_scenario_options(ev)
    ev.add_argument("--mode", choices=("grid", "physics"), default="grid")
    ev.add_argument("--episodes", type=_positive_int, default=100)
    ev.add_argument("--seed", type=_non_negative_int, default=0, help="seed of the first episode (episode k: seed + k)")
    ev.add_argument("--max-cycles", type=_positive_int, default=None, help="episode length in robot turns")
    ev.add_argument("--switch-to", default=None, type=_non_empty(POLICY_SPECS),
                    help="second policy of a schedule (the paper's switching policy)")
    ev.add_argument("--switch-after", type=_non_negative_int, default=None,
                    help="rounds after which --switch-to takes over")
    out = ev.add_mutually_exclusive_group()
    out.add_argument("--json", action="store_true", help="print the aggregate as one JSON object")
    out.add_argument("--csv", action="store_true", help="print one CSV row per episode")
    ev.add_argument("--quiet", action="store_true", help="no progress bar")
    ev.add_argument("--save", default=None, type=_output_arg(), metavar="JSON",
                    help="also write the aggregate to this JSON file")
    ev.add_argument("--why", action="store_true",
                    help="also sort the truncated episodes by why people were left inside (evac2d.eval.strandings)")

    cmp = sub.add_parser("compare", help="evaluate one policy in the grid and physics modes, side by side")
    cmp.add_argument("--policy", default=None, type=_non_empty(POLICY_SPECS), help=POLICY_SPECS)
    _add_scenario_options(cmp)
    cmp.add_argument("--episodes", type=_positive_int, default=20)
    cmp.add_argument("--seed", type=_non_negative_int, default=0)
    cmp.add_argument("--json", action="store_true")
    cmp.add_argument("--plot", default=None, type=_output_arg(".png"), metavar="PNG",
                     help="also write bar charts with 95 %% CIs")
    cmp.add_argument("--quiet", action="store_true")

    maps = sub.add_parser("maps", help="list the built-in maps, show one, or generate a building")
    maps_sub = maps.add_subparsers(dest="maps_command", metavar="ACTION")
    maps_sub.add_parser("list", help="list built-in maps")
    show = maps_sub.add_parser("show", help="print a map as in its file, or draw it (--out x.png)")
    show.add_argument("name", help="built-in map name, path to a .map file, or 'generated' (with --seed, --size)")
    show.add_argument("--out", type=_suffix_arg(".png"), default=None, metavar="PNG",
                      help="draw the map into this PNG instead of printing it")
    _add_generator_options(show, required=False)
    gen = maps_sub.add_parser("generate", help="write a generated building to a .map file")
    _add_generator_options(gen, required=True)
    gen.add_argument("--out", type=_suffix_arg(".map"), required=True, metavar="MAP", help="output .map file")

    ren = sub.add_parser("render", help="write a video (.mp4 or .gif) of one episode")
    ren.add_argument("--policy", default=None, type=_non_empty(POLICY_SPECS), help=POLICY_SPECS)
    _add_scenario_options(ren)
    ren.add_argument("--mode", choices=("grid", "physics"), default="grid")
    ren.add_argument("--seed", type=_non_negative_int, default=0)
    ren.add_argument("--out", type=_output_arg(".mp4", ".gif"), default="out/episode.mp4",
                     help="output file, .mp4 or .gif")
    ren.add_argument("--fps", type=_fps, default=10.0, help="frames per second, 0.1 to 120 (default 10)")
    ren.add_argument("--size", default="600x600", help="frame size WIDTHxHEIGHT in pixels")
    ren.add_argument("--compare", action="store_true", help="grid and physics side by side, same map and seed")
    ren.add_argument("--max-cycles", type=_positive_int, default=None)
    ren.add_argument("--vision", action="store_true", help="draw the humans' vision radius")
    ren.add_argument("--targets", action="store_true", help="draw a line from each human to its target")
    ren.add_argument("--trails", type=_non_negative_int, default=0, help="trail length in frames")

    plot = sub.add_parser("plot", help="result plots (PNG): learning curves, metric bars")
    plot_sub = plot.add_subparsers(dest="plot_command", metavar="KIND")
    curves = plot_sub.add_parser("curves", help="mean episodic reward against steps from training logs (a "
                                    "run that trained by cloning alone: its cloning rounds)")
    curves.add_argument("logs", nargs="+", help="progress.csv files or run folders (one curve each)")
    curves.add_argument("--out", type=_output_arg(".png"), required=True, help="output PNG")
    curves.add_argument("--smooth", type=_positive_int, default=1, help="moving-average window in log rows")
    bars = plot_sub.add_parser("bars", help="bar charts with 95 %% CIs from aggregates saved by evaluate --save")
    bars.add_argument("tables", nargs="+", help="JSON files written by evac2d evaluate --save")
    bars.add_argument("--metrics", default="steps,exited_pct,exited_paper_pct", help="comma-separated metrics")
    bars.add_argument("--out", type=_output_arg(".png"), required=True, help="output PNG")

    tr = sub.add_parser("train", help="train robots from a TOML recipe (or several, one after another or on Ray)")
    tr.add_argument("recipes", nargs="+", metavar="RECIPE", help="recipe file, e.g. policies/paper_baseline_dqn.toml")
    tr.add_argument("--address", default=None, type=_non_empty("a Ray address such as auto or HOST:6379"),
                    help="Ray cluster to join for backend = \"rllib\" recipes and --ray (default: RAY_ADDRESS, "
                         "else a local Ray)")
    tr.add_argument("--ray", action="store_true",
                    help="train the recipes side by side, each as one Ray task (any backend)")
    again = tr.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="continue from the latest checkpoint")
    again.add_argument("--overwrite", action="store_true",
                       help="start again although NAME.run/ holds an earlier run; it is moved aside to "
                            "NAME.run.old-<time>/ (nothing is deleted)")

    exp = sub.add_parser("experiments", help="the paper's experiments in one command (Tables I-IV, Figs. 4-5)")
    exp_sub = exp.add_subparsers(dest="experiments_command", metavar="SET")
    paper = exp_sub.add_parser("paper", help="train what is missing, evaluate every row, write DIR/REPORT.md")
    paper.add_argument("--tables", default="I,II,III,IV", help="comma-separated tables (default: I,II,III,IV)")
    paper.add_argument("--mode", default="grid", help="grid, physics or both (default: grid)")
    paper.add_argument("--jobs", type=_positive_int, default=1, help="trainings / evaluations at once, each "
                       "in its own process (default: 1, in this process)")
    paper.add_argument("--ray", action="store_true", help="train the missing policies side by side, each as "
                       "one Ray task (needs evac2d[ray]; a local Ray unless --address or RAY_ADDRESS)")
    paper.add_argument("--address", default=None, type=_non_empty("a Ray cluster address"),
                       help="with --ray: the Ray cluster to join (e.g. HOST:6379)")
    paper.add_argument("--quick", action="store_true", help="shrink every run to a smoke test")
    paper.add_argument("--out", default="out/paper", type=_non_empty("an output folder"),
                       help="output folder (default: out/paper)")

    bench = sub.add_parser("bench", help="print speed figures (grid, physics, rendering, training)")
    bench.add_argument("--only", default="grid,physics,render,training",
                       help="comma-separated parts to run (default: all)")
    bench.add_argument("--quick", action="store_true", help="shorter runs")

    val = sub.add_parser("validate", help="validate the physics humans: RiMEA 1/4/6/9/12, bottleneck flow, stress")
    val.add_argument("--quick", action="store_true", help="small versions (seconds instead of minutes)")
    val.add_argument("--out", type=_output_arg(".png"), default=None, metavar="PNG",
                     help="write the speed-density plot here")
    val.add_argument("--seed", type=_non_negative_int, default=0, help="seed of every scenario (default 0)")
    return parser


DEMO_METRICS = ("steps", "rounds", "evacuated_pct", "exited_paper_pct", "evac_rounds", "evac_time_s",
                "humans_stranded", "truncated")
"""The rows of the demo's side-by-side table."""


GRID_GUIDE = "evacuate_grid_tuned"
"""The shipped grid guide the demo runs: ``policies/evacuate_grid.toml`` (cloning, then PPO), then
``policies/evacuate_grid_tuned.toml`` (more PPO from those weights)."""


def demo_policies() -> list[tuple[str, str, dict[str, str]]]:
    """``(column title, policy spec, scenario changes)`` of the demo: the paper's DQN, then the evacuation guides."""
    from evac2d.shipped import shipped_policy_path

    columns = [("paper DQN, paper objective", default_policy(), {"objective": "paper"})]
    trained = shipped_policy_path(GRID_GUIDE)
    if trained is not None:
        columns.append(("trained guide, evacuate", str(trained), {"objective": "evacuate", "observation": "local"}))
    columns.append(("shepherd, evacuate", "shepherd", {"objective": "evacuate"}))
    return columns


def cmd_run(args: argparse.Namespace) -> int:
    from evac2d.eval.evaluate import evaluate_summary

    _check_outputs(None if args.no_video else args.video)
    base = ScenarioConfig()
    print(f"evac2d demo: the baseline scenario ({base.n_robots} robots, {base.n_humans} humans, "
          f"max_cycles {base.max_cycles}), grid mode, {args.episodes} episodes from seed {args.seed}")
    titles, summaries, filmed = [], [], None
    for title, spec, changes in demo_policies():
        # a guide trained on the local observation gets the window settings it was trained with
        policy, config = _policy_and_scenario(spec, dataclasses.replace(base, **changes), ["grid"], args)
        titles.append(title)
        summaries.append(evaluate_summary(policy, config, "grid", args.episodes, args.seed, progress=True))
        if filmed is None and changes.get("objective") == "evacuate":
            filmed = (config, policy)  # the video: the first evacuation guide, the trained one when shipped
    width = max(len(t) for t in titles) + 2
    print(f"{'metric':<18}" + "".join(f"{t:>{width}}" for t in titles))
    for name in DEMO_METRICS:
        cells = []
        for summary in summaries:
            s = summary[name]
            cells.append("-" if s["n"] == 0 else f"{s['mean']:.2f} +-{0.0 if s['n'] < 2 else s['ci95']:.2f}")
        print(f"{name:<18}" + "".join(f"{c:>{width}}" for c in cells))
    print("(mean +- 95 % CI half-width; evac_* only over episodes where everybody got out)")
    if not args.no_video and filmed is not None:
        from evac2d.viz.recording import render_mode_videos

        runs = {"grid": filmed, "physics": _physics_guide(filmed)}
        path, metrics, n_frames = render_mode_videos(runs, args.video, seed=args.seed)
        out = ", ".join(f"{mode} {m.evacuated_pct:.0f} % out" for mode, m in metrics.items())
        names = " beside ".join(f"{policy.name} in {mode}" for mode, (_, policy) in runs.items())
        print(f"video of episode seed {args.seed}, {names} ({n_frames} frames, {out}): {path}")
    return 0


def _physics_guide(filmed: tuple[ScenarioConfig, Any]) -> tuple[ScenarioConfig, Any]:
    """The physics half of the demo's video: the shipped physics guide (with the observation it was trained
    on), else the grid half's policy and scenario."""
    from evac2d.shipped import shipped_policy_path

    trained = shipped_policy_path("evacuate_physics")
    config, policy = filmed
    if trained is None or policy.name == "shepherd":
        return filmed
    base = dataclasses.replace(ScenarioConfig(), objective=config.objective, observation="local")
    physics_policy, physics_config = _policy_and_scenario(str(trained), base, ["physics"], argparse.Namespace())
    return physics_config, physics_policy


def cmd_evaluate(args: argparse.Namespace) -> int:
    from evac2d.eval.evaluate import evaluate
    from evac2d.eval.metrics import aggregate, format_table
    from evac2d.eval.policies import SwitchingPolicy

    if (args.switch_to is None) != (args.switch_after is None):
        raise InputError("--switch-to and --switch-after go together; valid: both or neither")
    _check_outputs(args.save)
    config = scenario_from_args(args)
    policy, config = _policy_and_scenario(default_policy() if args.policy is None else args.policy, config,
                                          [args.mode], args)
    if args.switch_to is not None:
        policy = SwitchingPolicy(policy, _checked_policy(args.switch_to, config, [args.mode]), args.switch_after)
    causes = None
    if args.why:
        from evac2d.eval.strandings import evaluate_strandings

        episodes, causes = evaluate_strandings(policy, config, args.mode, args.episodes, args.seed,
                                               progress=not args.quiet)
    else:
        episodes = evaluate(policy, config, args.mode, args.episodes, args.seed, progress=not args.quiet)
    summary = aggregate(episodes)
    if args.save:
        from evac2d.atomic import atomic_output

        with atomic_output(args.save) as tmp:
            tmp.write_text(json.dumps({"policy": policy.name, "mode": args.mode, "map": config.map,
                                       "metrics": _nan_to_none(summary)}, indent=1))
    if args.json:
        if causes is not None:
            from evac2d.eval.strandings import cause_counts

            summary = {**summary, "why": cause_counts(causes)}
        print(json.dumps(_nan_to_none(summary)))
    elif args.csv:
        names = list(episodes[0].as_dict())
        print(",".join(["episode", "seed", *names, *(["why"] if causes is not None else [])]))
        for k, e in enumerate(episodes):
            why = [] if causes is None else [causes[k] or ""]
            print(",".join([str(k), str(args.seed + k), *(f"{v:g}" for v in e.as_dict().values()), *why]))
    else:
        print(format_table(summary, f"{policy.name} on {config.map} ({args.mode}), {args.episodes} episodes, "
                                    f"seeds {args.seed}..{args.seed + args.episodes - 1}"))
        if causes is not None:
            from evac2d.eval.strandings import format_strandings

            print(format_strandings(causes, args.seed))
    return 0


def _nan_to_none(summary: dict) -> dict:
    return {k: {kk: (None if isinstance(v, float) and v != v else v) for kk, v in s.items()}
            for k, s in summary.items()}


def cmd_compare(args: argparse.Namespace) -> int:
    from evac2d.eval.evaluate import evaluate_summary

    _check_outputs(args.plot)
    config = scenario_from_args(args)
    policy, config = _policy_and_scenario(default_policy() if args.policy is None else args.policy, config,
                                          ["grid", "physics"], args)
    tables = {mode: evaluate_summary(policy, config, mode, args.episodes, args.seed, progress=not args.quiet)
              for mode in ("grid", "physics")}
    if args.plot:
        from evac2d.viz.plots import plot_metric_bars

        plot_metric_bars(tables, ["steps", "exited_pct", "exited_paper_pct", "time_s"], args.plot,
                         title=f"{policy.name} on {config.map}: grid vs physics")
    if args.json:
        print(json.dumps({m: _nan_to_none(t) for m, t in tables.items()}))
        return 0
    print(f"{policy.name} on {config.map}, {args.episodes} episodes, seeds from {args.seed}")
    print(f"{'metric':<18}{'grid':>22}{'physics':>22}")
    for name in tables["grid"]:
        cells = []
        for mode in ("grid", "physics"):
            s = tables[mode][name]
            cells.append("-" if s["mean"] != s["mean"] else
                         f"{s['mean']:.2f} ± {s['ci95']:.2f}" if s["ci95"] == s["ci95"] else f"{s['mean']:.2f}")
        print(f"{name:<18}{cells[0]:>22}{cells[1]:>22}")
    return 0


def cmd_maps(args: argparse.Namespace) -> int:
    from evac2d.config import GENERATED_MAP
    from evac2d.maps import builtin_map_names, load_map

    if args.maps_command in (None, "list"):
        for name in builtin_map_names():
            grid_map = load_map(name)
            rows, cols = grid_map.shape
            print(f"{name:<12} {rows}x{cols}  {len(grid_map.exit_groups)} door(s)  {grid_map.description}")
        return 0
    if args.maps_command == "generate" or args.name == GENERATED_MAP:
        grid_map = _generated_from_args(args)
    else:
        given = [f"--{k}" for k in ("seed", "size", "rooms", "exits", "density") if getattr(args, k) is not None]
        if given:
            raise InputError(f"{', '.join(given)}: only for 'maps show {GENERATED_MAP}' and 'maps generate'")
        grid_map = load_map(args.name)
    if args.maps_command == "generate":
        from evac2d.atomic import atomic_output

        with atomic_output(args.out) as tmp:
            tmp.write_text(grid_map.to_text(), encoding="utf-8")
        rows, cols = grid_map.shape
        print(f"wrote {args.out}: {grid_map.name}, {cols}x{rows} cells, {len(grid_map.exit_groups)} exit(s)")
    elif args.out:
        _save_map_png(grid_map, args.out)
        print(f"wrote {args.out}")
    else:
        print(grid_map.to_text(), end="")
    return 0


def _add_generator_options(parser: argparse.ArgumentParser, required: bool) -> None:
    parser.add_argument("--seed", type=_map_seed, required=required, default=None,
                        help="generator seed, an integer >= 0" + ("" if required else " (default 0)"))
    parser.add_argument("--size", type=_map_size, required=required, default=None, metavar="COLSxROWS",
                        help="map size in cells, 10x10 to 200x200" + ("" if required else " (default 30x20)"))
    parser.add_argument("--rooms", type=_generator_option("rooms"), default=None, metavar="LOW-HIGH",
                        help="room count range, e.g. 3-6 or 4 (default 2-8)")
    parser.add_argument("--exits", type=_generator_option("exits"), default=None, metavar="LOW-HIGH",
                        help="exit count range within 1-4 (default 1-4)")
    parser.add_argument("--density", type=_generator_option("density"), default=None,
                        help="share of the floor covered by pillars and furniture, 0 to 0.3 (default 0.04)")


def _generated_from_args(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    from evac2d.mapgen import GeneratorParams, generate_map

    options = {k: getattr(args, k) for k in ("rooms", "exits", "density") if getattr(args, k) is not None}
    seed = 0 if args.seed is None else args.seed
    size = (30, 20) if args.size is None else args.size
    try:
        params = GeneratorParams(**options)
    except ValueError as error:  # each option passed its own check; a combination of them did not
        raise InputError(f"--{' --'.join(options)}: {error}") from error
    return generate_map(seed, size, params)


def _map_seed(text: str) -> int:
    from evac2d.mapgen import check_seed

    try:
        return check_seed(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0, got {text!r}") from None


def _map_size(text: str) -> tuple[int, int]:
    from evac2d.mapgen import parse_size

    try:
        return parse_size(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("size ")) from None


def _generator_option(name: str):  # type: ignore[no-untyped-def]
    def parse(text: str) -> object:
        from evac2d.mapgen import GeneratorParams, parse_option

        try:
            value = parse_option(name, text)
            GeneratorParams(**{name: value})
        except ValueError as error:
            raise argparse.ArgumentTypeError(
                str(error).removeprefix(f"GeneratorParams.{name} ").removeprefix(f"{name} ")) from None
        return value

    parse.__name__ = name
    return parse


def _suffix_arg(suffix: str):  # type: ignore[no-untyped-def]
    def check(text: str) -> str:
        if not text.lower().endswith(suffix):
            raise argparse.ArgumentTypeError(f"must be a file name ending in {suffix}, got {text!r}")
        return text

    check.__name__ = suffix.lstrip(".")
    return check


def _save_map_png(grid_map, path: str) -> None:  # type: ignore[no-untyped-def]
    """Draw ``grid_map``: walls dark, exits green, marked spawn regions tinted (robots amber, humans blue)."""
    import numpy as np
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from evac2d.atomic import atomic_output

    image = np.ones(grid_map.shape + (3,))
    robot_marked, human_marked = grid_map.spawn_marked
    if human_marked:
        image[grid_map.human_spawn & grid_map.floor] = (0.78, 0.86, 1.0)
    if robot_marked:
        image[grid_map.robot_spawn & grid_map.floor] = (1.0, 0.88, 0.66)
    image[grid_map.walls] = (0.15, 0.15, 0.18)
    image[grid_map.exits] = (0.1, 0.7, 0.25)
    rows, cols = grid_map.shape
    scale = min(12.0, 900.0 / max(rows, cols))
    figure = Figure(figsize=(cols * scale / 100 + 0.4, rows * scale / 100 + 0.6), dpi=100)
    FigureCanvasAgg(figure)
    axes = figure.add_axes((0.02, 0.02, 0.96, 0.9))
    axes.imshow(image, interpolation="nearest")
    axes.set_axis_off()
    axes.set_title(f"{grid_map.name} ({cols}x{rows} cells, {grid_map.cell_size_m:g} m)", fontsize=9)
    with atomic_output(path, suffix=".partial.png") as tmp:
        figure.savefig(tmp, format="png")


def _size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size must look like 600x600 (WIDTHxHEIGHT in pixels), got {text!r}") from None
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise InputError(f"--size must be between 16 and 4096 pixels per side, got {text!r}")
    return width, height


def cmd_render(args: argparse.Namespace) -> int:
    from evac2d.viz.recording import render_episode_video

    width, height = _size(args.size)
    _check_outputs(args.out)
    config = scenario_from_args(args)
    modes = ["grid", "physics"] if args.compare else [args.mode]
    policy, config = _policy_and_scenario(default_policy() if args.policy is None else args.policy, config, modes,
                                          args)
    path, metrics, n_frames = render_episode_video(
        config, args.out, policy=policy, mode=args.mode, seed=args.seed, fps=args.fps, width_px=width,
        height_px=height, compare=args.compare, show_vision=args.vision, show_targets=args.targets,
        trail_length=args.trails)
    for mode, m in metrics.items():
        print(f"{mode}: {m.steps:.0f} steps, {m.rounds:.0f} rounds, {m.time_s:.1f} s, "
              f"{m.exited_pct:.0f} % exited ({m.exited_paper_pct:.0f} % paper)")
    print(f"wrote {path} ({n_frames} frames at {args.fps:g} fps)")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    from evac2d.viz import plots

    if args.plot_command is None:
        raise InputError("plot needs a kind: curves or bars (see evac2d plot --help)")
    _check_outputs(args.out)
    if args.plot_command == "curves":
        cloned_only = [_cloned_only(Path(p)) for p in args.logs]
        if any(cloned_only):
            if not all(cloned_only):
                names = ", ".join(Path(p).name for p, c in zip(args.logs, cloned_only) if c)
                raise InputError(f"{args.logs[cloned_only.index(False)]}: plot curves draws "
                                 f"cloning-only runs ({names}) or RL logs, not both on one chart")
            plots.plot_cloning_curves({Path(p).name: _read_cloning(Path(p)) for p in args.logs}, args.out)
        else:
            logs = [Path(p) / "progress.csv" if Path(p).is_dir() else Path(p) for p in args.logs]
            for log in logs:
                if not log.is_file():
                    raise FileNotFoundError(f"training log not found: {log}")
            runs = {log.parent.name if log.name == "progress.csv" else log.stem: _read_progress(log)
                    for log in logs}
            plots.plot_learning_curves(runs, args.out, smooth=args.smooth)
    elif args.plot_command == "bars":
        tables = {}
        for path in args.tables:
            try:
                saved = json.loads(Path(path).read_text(encoding="utf-8"))
                label = f"{saved['policy']} ({saved['mode']}, {saved['map']})"
                tables[label] = {k: {kk: (float("nan") if vv is None else vv) for kk, vv in v.items()}
                                 for k, v in saved["metrics"].items()}
            except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, AttributeError):
                raise InputError(f"{path}: not an aggregate written by 'evac2d evaluate --save'") from None
        metrics = [m.strip() for m in args.metrics.split(",") if m.strip()]
        known = sorted({m for table in tables.values() for m in table})
        unknown = [m for m in metrics if m not in known]
        if not metrics or unknown:
            raise InputError(f"--metrics {args.metrics!r}: {'no metric named' if not metrics else repr(unknown[0])}"
                             f" is in none of the tables; valid: comma-separated names among {', '.join(known)}")
        plots.plot_metric_bars(tables, metrics, args.out)
    print(f"wrote {args.out}")
    return 0


def _cloned_only(run: Path) -> bool:
    """A run folder that trained by behaviour cloning alone: a ``pretrain.json`` and an RL log without a row."""
    log = run / "progress.csv"
    return (run / "pretrain.json").is_file() and (not log.is_file() or not log.read_text(encoding="utf-8").strip())


def _read_cloning(run: Path) -> list[dict]:
    """The rounds of a run's ``pretrain.json``."""
    path = run / "pretrain.json"
    try:
        rounds = json.loads(path.read_text(encoding="utf-8"))["rounds"]
    except (UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        raise InputError(f"{path}: not a pretraining record (no 'rounds')") from None
    if not isinstance(rounds, list) or not rounds:
        raise InputError(f"{path}: 'rounds' holds no round")
    return rounds


def _read_progress(log: Path):  # type: ignore[no-untyped-def]
    """A training log; its ValueErrors (a missing column, a value that is no number) are about the file."""
    from evac2d.viz import plots

    try:
        return plots.load_progress_csv(log)
    except ValueError as error:
        if isinstance(error, InputError):
            raise
        text = str(error)
        raise InputError(text if text.startswith(str(log)) else f"{log}: {text}") from error


def _require_ray(option: str) -> None:
    """One line, not a traceback, when ``option`` needs Ray and it is not installed."""
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise InputError(f"{option}: needs Ray, which is not installed; pip install 'evac2d[ray]'")


def cmd_train(args: argparse.Namespace) -> int:
    from evac2d.training.train import run_training

    if not args.ray:
        from evac2d.training.recipe import load_recipe

        backends = [load_recipe(recipe).backend for recipe in args.recipes]  # all checked before the first trains
        if args.address is not None:
            for recipe, backend in zip(args.recipes, backends):
                if backend != "rllib":
                    raise InputError(f"--address: {recipe} trains with Stable-Baselines3 on this machine; valid: "
                                     "--address with backend = \"rllib\" recipes, or with --ray")
        for recipe in args.recipes:
            result = run_training(recipe, resume=args.resume, overwrite=args.overwrite, address=args.address)
            if result.interrupted:
                return 130  # the run kept a checkpoint (or its cloning rounds); the recipes after it are not started
        return 0
    _require_ray("--ray")
    from evac2d.training.ray_sweeps import run_rows_on_ray

    rows = run_rows_on_ray(args.recipes, resume=args.resume, overwrite=args.overwrite, address=args.address)
    for row in rows:
        if row.error is not None:
            print(f"{row.recipe}: failed: {row.error}")
            continue
        if row.card is None:
            print(f"{row.recipe}: interrupted after {row.steps} steps (resume it with --resume)")
            continue
        metrics = ((row.card or {}).get("evaluation") or {}).get("metrics") or {}
        evacuated = (metrics.get("evacuated_pct") or {}).get("mean")
        shown = "" if evacuated is None else f", {evacuated:.1f} % evacuated on the card's evaluation"
        print(f"{row.recipe}: {row.steps} steps{shown}")
    return 0 if all(row.error is None and row.card is not None for row in rows) else 1


def cmd_experiments(args: argparse.Namespace) -> int:
    if args.experiments_command is None:
        raise InputError("experiments needs a set: paper (see evac2d experiments --help)")
    from evac2d.experiments.paper import check_arguments, run_paper

    try:
        check_arguments(args.tables, args.mode, args.jobs)
    except ValueError as error:
        raise InputError(str(error)) from None
    if args.address and not args.ray:
        raise InputError("--address: only with --ray (the cluster the trainings run on)")
    if args.ray:
        _require_ray("--ray")
    try:
        run_paper(args.tables, args.mode, args.jobs, args.quick, args.out, ray=args.ray, address=args.address)
    except RuntimeError as error:  # a training failed: the message names it and its log
        print(f"evac2d experiments: {error}", file=sys.stderr)
        return 1
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    parts = [p.strip() for p in args.only.split(",") if p.strip()]
    valid = ("grid", "physics", "render", "training")
    for part in parts:
        if part not in valid:
            raise InputError(f"--only: unknown part {part!r}; valid: {', '.join(valid)}")
    if not parts:
        raise InputError(f"--only: no part in {args.only!r}; valid: a comma-separated list of {', '.join(valid)}")
    from evac2d import benchmarks

    benchmarks.run(parts, quick=args.quick)
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from evac2d.validation import format_case, run_suite

    _check_outputs(args.out)
    print(f"{'case':<46} {'measured':>9} {'expected':>13} {'unit':<8} {'':<5} detail", flush=True)
    result = run_suite(quick=args.quick, seed=args.seed, progress=lambda c: print(format_case(c), flush=True))
    failed = [c.case for c in result.cases if not c.passed]
    print(f"{len(result.cases) - len(failed)}/{len(result.cases)} passed"
          + (f"; failed: {', '.join(failed)}" if failed else ""))
    if args.out:
        from evac2d.viz.plots import fundamental_diagram_plot

        print(f"wrote {fundamental_diagram_plot(result.fd_points, args.out)}")
    return 0 if result.passed else 1


COMMANDS = {"run": cmd_run, "evaluate": cmd_evaluate, "compare": cmd_compare, "maps": cmd_maps,
            "render": cmd_render, "plot": cmd_plot, "train": cmd_train, "experiments": cmd_experiments,
            "bench": cmd_bench, "validate": cmd_validate}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``evac2d`` console script.

    Returns 0 on success; 2 after a one-line error about the input (argparse
    exits with 2 itself); 130 after Ctrl-C; 143 after ``SIGTERM`` during a
    file write (see :mod:`evac2d.atomic`). A bug raises, with its traceback.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    warnings.filterwarnings("ignore", module="stable_baselines3")
    from evac2d.atomic import Terminated

    try:
        return COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print("evac2d: interrupted", file=sys.stderr)
        return 130
    except Terminated as terminated:
        print(f"evac2d {args.command}: terminated (SIGTERM); no partial output left", file=sys.stderr)
        return int(terminated.code)
    except Exception as error:
        message = user_error_message(error)
        if message is None:
            raise
        print(f"evac2d {args.command}: error: {message}", file=sys.stderr)
        return 2
    finally:
        _forget_caught_interrupt()  # main returns its code: also 130 from a training that caught Ctrl-C itself


def _forget_caught_interrupt() -> None:
    """Keep ``python -m evac2d.cli`` exiting with main's code after a Ctrl-C that was caught.

    CPython (3.11 here) marks a ``KeyboardInterrupt`` that leaves an ``exec``
    or ``eval`` of a string (dataclasses and namedtuples make their methods
    so, often while a module is imported) as unhandled, even when a caller
    catches it, and then a ``-m`` run ends by re-raising ``SIGINT`` at exit
    instead of with its own exit code (the console script ``evac2d`` is not
    affected). The mark is cleared at the start of the next such ``exec``:
    this one runs nothing. An interrupt that does leave ``main`` sets it again.
    """
    exec("")  # an empty string: it clears the mark and runs nothing


if __name__ == "__main__":
    sys.exit(main())
