"""``haru-sim rl``: train Stable-Baselines3 baselines and score them next to the scripted agents.

* ``rl train --algo ppo --preset default --timesteps N --seed S [--n-envs 2] [--out DIR]
  [--set key=value ...]``: hyperparameters from ``agents/rl/<algo>.yml``; ``--set`` overrides an
  environment field (``physics=kinematic``, ``corpus=DIR``) or a hyperparameter
  (``learning_rate=1e-4``). Rerunning with the same ``--out`` resumes from the newest checkpoint
  and reaches the weights an unkilled run would have (see :mod:`haru_sim.training.checkpoints`).
  ``--seeds 0,1,2`` trains one run per seed under ``OUT/seed_<s>`` (``--engine local|ray``).
* ``rl eval --model PATH --algo ppo [--agents reactive,mmvap] [evaluate's options]``: writes an
  agent preset for the model under ``--out`` and runs :func:`haru_sim.evaluation.evaluate.evaluate`
  (the one episode runner) with it beside the scripted agents, printing the same table. Unless ``--set`` says otherwise,
  every agent runs in the environment settings the model was trained with (its
  ``config.json``), and on its corpus. ``--model`` repeated (one per training seed) adds a
  table of mean +- sd over the models (``OUT/seeds.md``).
* ``rl plot --run DIR``: the training curve PNG (Monitor returns, validation returns).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from haru_sim.cli.evaluate import _common, _ints, nonnegative_int, parse_sets, positive_int
from haru_sim.errors import ConfigError
from haru_sim.policies.learned import ALGOS

# Training-only env settings that the evaluation sets itself (or must not inherit).
_NOT_FOR_EVAL = ("preset", "corpus", "split", "dialogue_id", "obs_mode", "action_mode")


def register(subparsers) -> None:
    rl = subparsers.add_parser("rl", help="reinforcement-learning baselines (Stable-Baselines3)")
    sub = rl.add_subparsers(dest="rl_command", required=True, metavar="RL_COMMAND")

    t = sub.add_parser("train", help="train PPO / A2C / DQN / RecurrentPPO (ppo_lstm; resumes from the last checkpoint)")
    t.add_argument("--algo", default="ppo", choices=ALGOS)
    t.add_argument("--preset", default="default", help="environment preset (envs/<name>.yaml)")
    t.add_argument("--timesteps", type=positive_int, default=None,
                   help="total env steps (default: n_timesteps of agents/rl/<algo>.yml)")
    t.add_argument("--seed", type=nonnegative_int, default=0)
    t.add_argument("--seeds", default=None,
                   help="comma-separated seeds: one run each under OUT/seed_<s> (overrides --seed)")
    t.add_argument("--n-envs", type=positive_int, default=None, help="parallel envs (default: the YAML's)")
    t.add_argument("--vec-env", default="subproc", choices=("subproc", "vector"),
                   help="subproc: one process per env (SB3); vector: the --n-envs episodes "
                        "stepped at once in one process (kinematic physics only)")
    t.add_argument("--out", default=None, help="output folder (default runs/rl/<algo>_<preset>)")
    t.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE", default=[],
                   help="env field or hyperparameter override (repeatable)")
    t.add_argument("--hyperparams", default=None, help="zoo YAML (default agents/rl/<algo>.yml)")
    t.add_argument("--checkpoint-freq", type=nonnegative_int, default=25_000, help="env steps (0: off)")
    # An evaluation of 4 x 1200-step episodes every 25k steps costs about 20 % extra steps.
    t.add_argument("--eval-freq", type=nonnegative_int, default=25_000, help="env steps (0: off)")
    t.add_argument("--eval-episodes", type=positive_int, default=4, help="validation episodes per eval")
    t.add_argument("--eval-set", dest="eval_sets", action="append", metavar="KEY=VALUE",
                   default=[], help="env setting of the validation episodes (corpus=DIR, "
                                    "annotations=DIR: validate on another corpus; repeatable)")
    t.add_argument("--no-resume", action="store_true", help="start over even if OUT has a run")
    t.add_argument("--engine", default="local", choices=("local", "ray"),
                   help="where --seeds runs go (ray: pip install 'haru-sim[ray]')")
    t.add_argument("--workers", type=positive_int, default=1, help="seeds trained at once (default 1)")
    t.add_argument("--verbose", type=nonnegative_int, default=0)
    t.set_defaults(func=_train)

    s = sub.add_parser("search", help="grid search on the validation split (never test)")
    s.add_argument("--algo", default="ppo", choices=ALGOS)
    s.add_argument("--grid", dest="grid", action="append", metavar="KEY=V1,V2", required=True,
                   help="a hyperparameter, zoo key (frame_stack) or env field and its values "
                        "(repeatable; every combination is a trial)")
    s.add_argument("--timesteps", type=positive_int, required=True, help="env steps per trial")
    s.add_argument("--objective", default=None,
                   help="haru-sim tune's objective language over validation metrics "
                        "(default: gaze_correctness + mediation_recall - 0.5*inappropriate)")
    s.add_argument("--preset", default="default")
    s.add_argument("--seed", type=nonnegative_int, default=0)
    s.add_argument("--n-envs", type=positive_int, default=None)
    s.add_argument("--set", dest="sets", action="append", metavar="KEY=VALUE", default=[])
    s.add_argument("--eval-set", dest="eval_sets", action="append", metavar="KEY=VALUE",
                   default=[], help="env setting of the validation episodes (corpus=DIR, ...)")
    s.add_argument("--eval-episodes", type=positive_int, default=7)
    s.add_argument("--hyperparams", default=None)
    s.add_argument("--out", default=None, help="output folder (default runs/rl/search_<algo>)")
    s.set_defaults(func=_search)

    e = sub.add_parser("eval", help="score a trained model next to the scripted agents")
    e.add_argument("--model", required=True, action="append",
                   help="a model .zip from rl train; repeat for one model per training seed "
                        "(then a mean +- sd over them is printed too)")
    e.add_argument("--algo", default="ppo", choices=ALGOS)
    e.add_argument("--name", default=None, help="the learned agent's name (default: the algo)")
    e.add_argument("--agents", default="reactive,mmvap", help="scripted agents beside it")
    e.add_argument("--seeds", default="0,1,2", help="comma-separated seeds (default 0,1,2)")
    e.add_argument("--baseline", default=None,
                   help="agent the paired differences are against (default: reactive when it "
                        "is evaluated, else none)")
    _common(e, "out/rl_eval")
    e.set_defaults(func=_eval)

    c = sub.add_parser("curves", help="learning curves per algorithm over seeds, scripted "
                                      "agents' levels as lines")
    c.add_argument("--run", dest="runs", action="append", required=True, metavar="ALGO=DIR",
                   help="a label and an rl train --seeds folder (repeatable)")
    c.add_argument("--agents", default="reactive_tuned,mmvap",
                   help="scripted agents drawn as levels ('' for none)")
    c.add_argument("--level-episodes", type=positive_int, default=6,
                   help="training-split episodes per scripted agent")
    c.add_argument("--levels", default=None,
                   help="levels JSON: read when it exists, else computed and written there "
                        "(default OUT with .levels.json)")
    c.add_argument("--window", type=positive_int, default=10, help="episodes in the trailing mean")
    c.add_argument("--title", default="")
    c.add_argument("--out", default="docs/figures/rl_curves.png")
    c.set_defaults(func=_curves)

    p = sub.add_parser("plot", help="training curve PNG of a run (Monitor files, evaluations)")
    p.add_argument("--run", required=True, help="an rl train output folder")
    p.add_argument("--out", default=None, help="PNG path (default RUN/training_curve.png)")
    p.add_argument("--window", type=positive_int, default=10, help="episodes in the rolling mean")
    p.set_defaults(func=_plot)


def _train(args: argparse.Namespace) -> int:
    from haru_sim.training import train_rl, train_seeds

    out = args.out or f"runs/rl/{args.algo}_{args.preset}"
    kw = {"preset": args.preset, "timesteps": args.timesteps, "n_envs": args.n_envs,
          "overrides": parse_sets(args.sets), "resume": not args.no_resume,
          "hyperparams_path": args.hyperparams, "checkpoint_freq": args.checkpoint_freq,
          "eval_freq": args.eval_freq, "n_eval_episodes": args.eval_episodes,
          "eval_overrides": parse_sets(args.eval_sets),
          "verbose": args.verbose, "vec_env": args.vec_env}
    if args.seeds:
        results = train_seeds(args.algo, _ints(args.seeds), out, engine=args.engine,
                              workers=args.workers, **kw)
    else:
        results = [train_rl(args.algo, seed=args.seed, out_dir=out, **kw)]
    for r in results:
        start = f" (resumed from {r.resumed_from})" if r.resumed_from else ""
        print(f"{args.algo} seed {r.config['seed']}: {r.num_timesteps} steps{start} in "
              f"{r.wall_s:.1f} s -> {r.model_path}")
    return 0


def _search(args: argparse.Namespace) -> int:
    import yaml

    from haru_sim.training.search import DEFAULT_OBJECTIVE, grid_search

    grid: dict[str, list] = {}
    for item in args.grid:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise ConfigError(f"--grid expects KEY=V1,V2,..., got {item!r}", field="--grid")
        grid[key.strip()] = [yaml.safe_load(v) for v in values.split(",")]
    out = args.out or f"runs/rl/search_{args.algo}"
    result = grid_search(args.algo, grid, out, timesteps=args.timesteps,
                         objective=args.objective or DEFAULT_OBJECTIVE, seed=args.seed,
                         overrides=parse_sets(args.sets), n_eval_episodes=args.eval_episodes,
                         preset=args.preset, n_envs=args.n_envs,
                         hyperparams_path=args.hyperparams,
                         eval_overrides=parse_sets(args.eval_sets))
    for t in result.trials:
        print(", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in t.items()))
    print(f"best: {result.best}\nwrote {Path(out) / 'trials.csv'}, {Path(out) / 'search.json'}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    from haru_sim.evaluation.evaluate import evaluate
    from haru_sim.training import seed_summary, write_agent_preset

    models = [Path(m) for m in args.model]
    for m in models:
        if not m.is_file():
            raise ConfigError(f"--model {m}: model not found", source=m, field="--model")
    overrides, corpus = _train_env(models[0])
    overrides.update(parse_sets(args.sets))
    name = args.name or args.algo
    names = _model_names(name, models)
    presets = [str(write_agent_preset(m, args.algo, Path(args.out) / "agents" / f"{n}.yaml"))
               for m, n in zip(models, names, strict=True)]
    scripted = [a.strip() for a in args.agents.split(",") if a.strip()]
    result = evaluate(scripted + presets, preset=args.preset, corpus=args.corpus or corpus,
                      split=args.split, seeds=_ints(args.seeds), out_dir=args.out,
                      workers=args.workers, overrides=overrides,
                      max_dialogues=args.max_dialogues, baseline=args.baseline,
                      progress=not args.no_progress, engine=args.engine,
                      windows=args.windows, max_windows=args.max_windows)
    print(result.markdown())
    if len(models) > 1:
        others = [n for n in result.meta["agents"] if n not in names]
        table = seed_summary(result.rows, names, others, label=name)
        (Path(args.out) / "seeds.md").write_text(table + "\n")
        print(f"\n{name} over {len(models)} training seeds (mean ± sd of the per-model means):\n")
        print(table)
    print("wrote " + ", ".join(str(p) for p in result.paths.values()))
    return 0


def _model_names(name: str, models: list[Path]) -> list[str]:
    """One agent name per model: ``name`` alone, else ``name_<run folder>`` (``ppo_seed_0``),
    or ``name_<i>`` when run folders repeat."""
    if len(models) == 1:
        return [name]
    # best/best_model.zip and checkpoints/*.zip name their run folder, one level up;
    # imitation/bc_model.zip (the clone a run started from) too, as <run>_bc.
    runs = [m.parent.parent if m.parent.name in ("best", "checkpoints", "imitation")
            else m.parent for m in models]
    tags = [r.name + ("_bc" if m.parent.name == "imitation" else "")
            for r, m in zip(runs, models, strict=True)]
    if len(set(tags)) < len(tags):
        tags = [str(i) for i in range(len(models))]
    return [f"{name}_{t}" for t in tags]


def _curves(args: argparse.Namespace) -> int:
    from haru_sim.training.curves import (
        plot_algorithm_curves,
        scripted_levels,
        seed_runs,
        write_levels,
    )

    runs = {}
    for item in args.runs:
        label, sep, folder = item.partition("=")
        if not sep or not label or not folder:
            raise ConfigError(f"--run expects ALGO=DIR, got {item!r}", field="--run")
        runs[label] = seed_runs(folder)
    levels_path = Path(args.levels or str(Path(args.out).with_suffix("")) + ".levels.json")
    agents = [a.strip() for a in args.agents.split(",") if a.strip()]
    if levels_path.is_file():
        levels = json.loads(levels_path.read_text())
    elif agents:
        first = next(iter(runs.values()))[0]
        levels = scripted_levels(agents, first / "config.json", args.level_episodes)
        write_levels(levels, levels_path)
        print(f"wrote {levels_path}")
    else:
        levels = {}
    print(f"wrote {plot_algorithm_curves(runs, args.out, levels=levels, window=args.window, title=args.title)}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from haru_sim.training import plot_training_curve

    print(f"wrote {plot_training_curve(args.run, args.out, args.window)}")
    return 0


def _train_env(model: Path) -> tuple[dict, str | None]:
    """The env settings (minus the spaces and data) and corpus of the run that saved ``model``,
    from the ``config.json`` beside it (or one folder up, for best/ and checkpoints/)."""
    for d in (model.parent, model.parent.parent):
        cfg = d / "config.json"
        if cfg.is_file():
            env = dict(json.loads(cfg.read_text()).get("env_kwargs") or {})
            corpus = env.get("corpus")
            return {k: v for k, v in env.items() if k not in _NOT_FOR_EVAL}, corpus
    return {}, None
