"""One chip of the bring-up yield sweep, taken apart: what the plan said, how each trial ended, and
which rings missed (docs/bring-up.md, "What the tables say").

Run:  python -m tools.benchmarks.diagnose_bringup --rows 4 --sigma 0.4 --seed 30
      python -m tools.benchmarks.diagnose_bringup --rows 4 --sigma 0.4 --seed 30 --trial 7 --ring 3,0
      python -m tools.benchmarks.diagnose_bringup --rows 4 --sigma 0.5 --seed 14 --patience 10

The chip, its targets and its trial chip are those of ``chil sweep --param fab_resonance_sigma_nm
--values SIGMA --plan auto --trials 8 --rows R --cols R`` (seed = chip index with ``--seed 0``). With
``--trial`` and ``--ring`` it also prints the ring's true weight at P = 0 with the row's other rings
where that trial left them (is the pair of targets jointly reachable on the left branch?). Twin only:
it reads the twin's fabrication sample for the identification error.
"""

import argparse

import numpy as np

from chil import prepare
from chil.control import DEFAULT_METHOD, program
from chil.experiments.sweeps import chip_params, oracle_ring_map, task_trials
from chil.metrics import bit_precision
from chil.twin import make_twin


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=4, help="rows = cols of the bank")
    ap.add_argument("--sigma", type=float, default=0.5, help="fab_resonance_sigma_nm")
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--trials", type=int, default=8)
    ap.add_argument("--patience", type=int, default=None, help="override the method's stop-rule patience")
    ap.add_argument("--plan", default="auto", help="the sweep's --plan: auto (default), check or none")
    ap.add_argument("--trial", type=int, default=None)
    ap.add_argument("--ring", default=None, help="row,col")
    a = ap.parse_args()
    n = a.rows
    task = dict(name="fab_resonance_sigma_nm", value=a.sigma, seed=a.seed, rows=n, cols=n, trials=a.trials, fixed={})
    chip = make_twin(chip_params(task), seed=a.seed)
    session = prepare(chip, bringup=a.plan)  # as `chil sweep --plan PLAN` prepares the chip
    model, init, plan, cal = session.model, session.init, session.plan, session.calibration
    if plan is None:
        raise SystemExit(f"--plan {a.plan} did not bring this chip up (no channel plan to take apart)")
    truth = oracle_ring_map(make_twin(chip_params(task), seed=a.seed))
    err = plan.ring_map.lambda0_nm - truth.lambda0_nm
    err = (err + truth.fsr_nm / 2) % truth.fsr_nm - truth.fsr_nm / 2
    print("channels (nm)", np.round(plan.wavelengths_nm, 4), "spacing", np.round(np.diff(plan.wavelengths_nm), 3))
    print(
        "plan feasible", plan.feasible, "ruled out", plan.unreachable_rings(), "right branch", plan.right_branch_rings()
    )
    print("left-branch margin (nm)\n", np.round(plan.margin_nm, 3))
    print("identification error (pm)\n", np.round(err * 1e3).astype(int))
    print("initialisation flagged", list(init.flagged_rings))
    trial, targets, p0 = task_trials({**task, "name": "fab_resonance_sigma_nm"}, chip, init)
    extra = {} if a.patience is None else {"patience": a.patience}
    res = program(
        trial, targets, model, method=DEFAULT_METHOD, p0_mA2=p0, target_bits=9.0, calibration=cal, plan=plan, **extra
    )
    tw = trial.true_weights(res.p_mA2)
    print(f"pooled true bits {float(bit_precision(tw, targets, axis=None)):.2f}")
    print("trials", [s.name for s in res.trial_outcome], "iterations", np.asarray(res.iterations).tolist())
    for t, i, j in np.argwhere(np.abs(tw - targets) > 0.01):
        print(f"  trial {t} ring ({i},{j}): target {targets[t, i, j]:.3f}, true weight {tw[t, i, j]:.3f}")
    if a.trial is not None and a.ring is not None:
        i, j = (int(v) for v in a.ring.split(","))
        q = np.array(res.p_mA2[a.trial])
        q[i, j] = 0.0
        w = trial.true_weights(np.broadcast_to(q, targets.shape))[a.trial]
        print(
            f"ring ({i},{j}) at P = 0, the row's others where trial {a.trial} left them: true weight {w[i, j]:.3f} "
            f"(target {targets[a.trial, i, j]:.3f}; row targets {np.round(targets[a.trial, i], 3).tolist()})"
        )


if __name__ == "__main__":
    main()
