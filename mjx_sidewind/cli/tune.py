"""`mjx-sidewind tune`: gradient-based tuning of the gait, reported on held-out initial
conditions (`mjx_sidewind.tune`)."""

from __future__ import annotations

import sys

from mjx_sidewind.cli.common import add_physical_arguments, json_text, physical_values

__all__ = ["add_parser", "execute"]


def add_parser(sub) -> None:
  from mjx_sidewind.backends import NAMES
  from mjx_sidewind.tune import BOUNDS, ESTIMATORS as tune_estimators, OBJECTIVES, TuneConfig
  d = TuneConfig()
  p = sub.add_parser("tune", help="tune gait parameters by gradient ascent through the simulation",
                     description="Optimizes gait parameters and compliance with optax, by "
                     "forward-mode gradients through MJX or randomized smoothing on any "
                     "backend; reports the true metric on held-out initial conditions.")
  p.add_argument("--objective", default=d.objective, choices=tuple(OBJECTIVES))
  p.add_argument("--params", nargs="+", default=list(d.params), choices=tuple(BOUNDS))
  p.add_argument("--iterations", type=int, default=d.iterations)
  p.add_argument("--learning-rate", type=float, default=d.learning_rate)
  p.add_argument("--n-ic", type=int, default=d.n_ic, help="initial conditions per gradient")
  p.add_argument("--horizon-cycles", type=float, default=d.horizon_cycles)
  p.add_argument("--settle-cycles", type=float, default=d.settle_cycles)
  p.add_argument("--start-amp-h", type=float, default=None, help="starting A_H, deg")
  p.add_argument("--start-G", type=float, default=None, help="starting G")
  p.add_argument("--heldout-n", type=int, default=d.heldout_n)
  p.add_argument("--estimator", default=None, choices=tune_estimators,
                 help="forward: forward-mode gradients through MJX; smoothing: randomized "
                 "smoothing from batched rollouts on --backend (default: forward on a GPU or "
                 "TPU, smoothing on a CPU, where forward mode compiles for minutes)")
  p.add_argument("--smoothing-sigma", type=float, default=d.smoothing_sigma,
                 help="std of the smoothing perturbations (logit space)")
  p.add_argument("--smoothing-pairs", type=int, default=d.smoothing_pairs,
                 help="antithetic pairs per smoothed gradient")
  p.add_argument("--backend", default="auto", choices=("auto", *NAMES),
                 help="backend of the held-out evaluation and of the smoothing rollouts "
                 "(forward-mode gradients always run MJX)")
  p.add_argument("--baseline", action="store_true",
                 help="also run random search and CMA-ES, each with the same simulated-step "
                 "budget")
  p.add_argument("--figure", default=None, help="write the objective/parameter figure here")
  p.add_argument("--seed", type=int, default=0)
  add_physical_arguments(p)
  p.add_argument("--json", action="store_true")


def execute(args) -> int:
  from mjx_sidewind import tune
  from mjx_sidewind import backends
  from mjx_sidewind.rollout import Simulator
  from mjx_sidewind.validate import check_int_range, check_output_file

  backend = backends.auto() if args.backend == "auto" else args.backend
  estimator = args.estimator or tune.default_estimator()
  cfg = tune.TuneConfig(objective=args.objective, params=tuple(args.params),
                        iterations=args.iterations, learning_rate=args.learning_rate,
                        n_ic=args.n_ic, horizon_cycles=args.horizon_cycles,
                        settle_cycles=args.settle_cycles, heldout_n=args.heldout_n,
                        seed=args.seed, estimator=estimator,
                        backend=backends.GRADIENT if estimator == "forward" else backend,
                        smoothing_sigma=args.smoothing_sigma,
                        smoothing_pairs=args.smoothing_pairs)
  check_int_range("--seed", args.seed, 0, 2**32 - 2)  # random search takes seed + 1
  check_output_file("--figure", args.figure, (".png", ".svg", ".pdf"))
  physical = physical_values(args)
  start = tune.start_gait(physical, args.start_amp_h, args.start_G, cfg.params)
  tuner = tune.Tuner(cfg, sim=Simulator(terrain=cfg.terrain, physical=physical), start=start)

  def log(r):
    if not args.json:
      params = " ".join(f"{k}={v:.4g}" for k, v in r["params"].items())
      print(f"iter {r['iteration']:3d}  objective {r['objective']:.5g}  |grad| "
            f"{r['grad_norm']:.3g}  {params}  ({r['wall_s']:.1f} s)", flush=True)

  result = tuner.run(log)
  initial, name = tuner.heldout_metric(result["params_initial"], backend)
  final, _ = tuner.heldout_metric(result["params_final"], backend)
  result.update({"heldout_metric": name, "heldout_metric_initial": initial,
                 "heldout_metric_final": final, "heldout_backend": backend,
                 "heldout_n": cfg.heldout_n})
  if args.baseline:
    budget = result["steps_per_iteration"] * len(result["history"])
    candidates = max(1, budget // tuner.steps_per_evaluation)
    for key, search in (("random_search", tune.random_search), ("cma_es", tune.cma_es)):
      found = search(tuner, candidates, args.seed + 1)
      found["heldout_metric"] = (tuner.heldout_metric(found["params"], backend)[0]
                                 if found["params"] is not None else float("nan"))
      result[key] = found
  if args.json:
    print(json_text(result), flush=True)
  else:
    print(f"held-out {name}: {initial:.4g} (initial) -> {final:.4g} (tuned), "
          f"{cfg.heldout_n} initial conditions on {backend}")
    if args.baseline:
      for key, label in (("random_search", "random search"), ("cma_es", "CMA-ES")):
        s = result[key]
        print(f"{label}, {len(s['objectives'])} candidates ({s['steps']} env-steps): best "
              f"objective {s['best_objective']:.4g}, held-out {name} {s['heldout_metric']:.4g}")
  if args.figure:  # after the result is printed: a failure here loses nothing
    sys.stdout.flush()
    tune.plot_history(result, args.figure)
  return 0
