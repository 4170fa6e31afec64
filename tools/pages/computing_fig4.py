"""docs/computing.md, the matrix-vector products and the eigen-solver (Fig. 4)."""

from __future__ import annotations

from tools.pages.computing_format import PAPER_KEYS, cmd, g, row, table, yes


# ---------------------------------------------------------------------------------------------- MVM
def mvm_section(f4: dict) -> str:
    n = f4["n_average"]
    names = {"no_averaging": "1 / 1 (the paper's bench)", "averaged_programming": f"{n} / 1", "averaged": f"{n} / {n}"}
    rows = [
        row(
            names[k],
            f"{m['programmed_bits_measured']:.2f} bit ({m['programmed_bits_true']:.2f})",
            g(m["error_mean"]),
            g(m["error_max"]),
            f"{m['output_bits']:.1f}",
            g(m["relative_error_mean"]),
        )
        for k, m in f4["mvm"].items()
    ]
    m0 = next(iter(f4["mvm"].values()))
    tr = f4["t_range"]
    head = (
        "averaging (programming / products)",
        "bank precision, measured (true)",
        "mean error",
        "worst case",
        "output bits (log2(2/RMS))",
        "mean norm(dy)/norm(y)",
    )
    return f"""## Real-valued matrix-vector multiplication (Supplementary 8)

* The transmission window [t_min, t_max] is **measured on the chip** (`measure_range`): every ring
  is programmed to a low and to a high probe; a probe that some ring misses by more than 0.01 is
  moved inwards by 0.02 and tried again. On `paper-4x4` this gives [{tr["t_min"]:.2f}, {tr["t_max"]:.2f}].
* Supplementary 8's map (`scaling="paper"`): W = A / max|A| is programmed as T = (W - b)/k, and
  **W x = k y + b (sum_j x_j) for every output** (the paper's "k y + b x" is shorthand;
  `tests/test_mvm.py::test_bias_term_is_b_times_sum_of_inputs_for_every_output`). The default,
  `scaling="fit"`, maps each tile's own [min A, max A] onto [t_min, t_max] with the same exact bias
  algebra (A x = gain T x + offset sum x): a matrix that does not span a symmetric range uses the
  whole window, and the bank's error reaches A multiplied by a smaller gain.
* Real inputs: x = x+ - x-, two passes, subtracted (a pass whose part is all zero is skipped).
  Inputs are divided by max|x| into relative channel powers [0, 1] and the result is scaled back.
  Matrices larger than the bank are cut into bank-sized tiles, each programmed once; a product
  re-applies each tile's stored controls. `matmat(X, n_average=...)` takes one averaging per column.

MVM error against numpy: {m0["n_matrices"]} random 4 x 4 matrices with entries in [-1, 1], {m0["n_vectors"]} random
input vectors each in [-1, 1], scaling `{m0["scaling"]}`, programmed with `{m0["method"]}`; the error is
|y_chip - y_numpy| over the full output scale n max|A| max|x| (`mvm` block of the record of
{cmd(f4)}):

{table(head, rows)}
"""


# ---------------------------------------------------------------------------------------------- Fig. 4
def _reached_text(reached: dict) -> str:
    missed = [k.split("_")[0] for k, v in reached.items() if not v]
    return "all three" if not missed else "not " + ", ".join(missed)


def fig4_main(f4: dict, paper: dict) -> str:
    p, s4, q4 = f4["paper"], f4["sizes"]["4"], paper["sizes"]["4"]
    rows = [row(label, g(p[k]), g(s4[k]), yes(s4[k] <= p[k]), g(q4[k]), yes(q4[k] <= p[k])) for k, label in PAPER_KEYS]
    head = (
        f"4 x 4, mean over {s4['n_matrices']} matrices",
        "paper",
        "twin, fit scaling (default)",
        "reached?",
        "twin, paper scaling",
        "reached?",
    )
    fit_ok = all(s4[k] <= p[k] for k, _ in PAPER_KEYS)
    paper_ok = all(q4[k] <= p[k] for k, _ in PAPER_KEYS)
    fit_text = "all three of the paper's numbers are reached" if fit_ok else "not all three paper numbers are reached"
    paper_text = "they are reached too" if paper_ok else "they are not all reached"
    return f"""## Eigen-solver (Fig. 4)

Power iteration (eq. 4) with every A v on the chip, the Rayleigh quotient (eq. 5) from one more
chip product, deflation A <- A - lambda v v^T with the deflated matrix **programmed again** for
every pair (`--method`, default the paper's rule `{f4["method"]}`, readings averaged {f4["n_average"]} times). Before
each Rayleigh product {f4["correct_steps_before_rayleigh"]} correction steps take out the drift of the power iterations
(`PhotonicMatrix.correct`, `--correct-steps`). Errors against `numpy.linalg.eigh` (pairs by
descending |lambda|): eq. 6, eq. 7, and eq. 8 as an RMS (the paper prints it without the square).
Matrices: random symmetric, upper triangle uniform in [0, 1]; stop when 1 - |v_k . v_(k+1)| <
{f4["tolerance"]:g} or after {f4["max_iterations"]} products. The matrices run in lock-step on a batched twin
(one matrix per trial, the same fabricated bank, independent noise).

**Averaging that rises as the iteration converges** (`chil.apps.eigen.Averaging`, `--averaging
adaptive`, the default): a matrix starts with single readings; whenever 1 - |cos| between
successive iterates stops falling (the noise floor of the present averaging, which falls as 1/n),
its averaging moves up the ladder {s4["averaging_levels"]}; the Rayleigh product uses the top rung.

Commands: {cmd(f4)} (the default, `--scaling fit`) and {cmd(paper)}; panels
`docs/figures/fig4/fig4b_errors.png`, `fig4cd_example.png`, `fig4_sizes.png` (and the same under
`fig4-paper/`).

{table(head, rows)}

With the default scaling {fit_text}; with the paper's own scaling {paper_text}.
"""


def fig4_limits(f4: dict, paper: dict, limits: dict) -> str:
    lv = limits["variants"]
    head = (
        "variant",
        "eigvec error",
        "eigval error",
        "bank part",
        "decomposition error",
        "readings averaged in the power iterations (per matrix)",
        "lab time per matrix",
        "paper's numbers",
    )
    rows = [
        row(
            name,
            g(r["eigvec_error_mean"]),
            g(r["eigval_error_mean"]),
            g(r["eigval_error_bank_part_mean"]),
            g(r["decomposition_error_mean"]),
            f"{sum(r['averaged_readings_per_pair']):,.0f}",
            f"{r['cost']['lab_time_s']:.0f} s",
            _reached_text(r["paper_reached"]),
        )
        for name, r in lv.items()
    ]
    pa, pw = lv["paper, adaptive"], lv["paper, no temperature wander"]
    fa, ff = lv["fit, adaptive (default)"], lv["fit, fixed averaging"]
    steps = ", ".join(
        g(lv[k]["eigval_error_mean"])
        for k in (
            "paper, 0 correction steps",
            "paper, adaptive",
            "paper, 6 correction steps",
            "paper, 10 correction steps",
        )
    )
    avgs = ", ".join(
        g(lv[k]["eigval_error_mean"])
        for k in ("paper, 30 readings averaged", "paper, adaptive", "paper, 300 readings averaged")
    )
    target = f4["paper"]["eigval_error_mean"]
    bank = g(pa["eigval_error_bank_part_mean"])
    t_fa, t_ff = f"{fa['cost']['lab_time_s']:.0f} s", f"{ff['cost']['lab_time_s']:.0f} s"
    cannot = paper["sizes"]["4"]["eigval_error_mean"] > target
    best_paper = min(r["eigval_error_mean"] for k, r in lv.items() if k.startswith("paper") and "wander" not in k)
    return f"""### Why the paper's scaling does not reach {g(target)} here (measured)

The eigenvalue is first order in the bank's error E at the moment of the Rayleigh product
(lambda_chip - lambda = v^T E v + that product's noise), the eigenvector only second order. The
column "bank part" is |v^T E v| with E from the twin's true weights when the Rayleigh product starts
(twin-only ground truth, `eigval_error_bank_part_mean`). Same 4 x 4 matrices and bank, one thing
changed at a time (command {cmd(limits)}, record `docs/figures/fig4-limits/fig4_limits.json`):

{table(head, rows)}

* With A / max|A| the gain from transmission to matrix units is max|A| k (k = 2 / (t_max - t_min));
  the fit map halves it for a non-negative matrix, and the eigenvalue error follows
  ({g(pa["eigval_error_mean"])} with the paper's map, {g(fa["eigval_error_mean"])} with the fit).
* The bank part is most of the eigenvalue error ({bank} of {g(pa["eigval_error_mean"])} with the paper's
  scaling): the bank's state when the product starts, not the product's reading noise, sets it.
* That state is limited by the chip's temperature wander (the twin's 1e-4 K/sqrt(s), `chil params`):
  more correction steps (0, 3, 6, 10: {steps}) or more averaging (30, 100, 300 readings:
  {avgs}) take longer, and the wander acts for longer; the best variant with the wander
  gives {g(best_paper)}. Without the wander the same procedure gives {g(pw["eigval_error_mean"])}.
  {
        "So on this twin the paper's scaling cannot reach the paper's eigenvalue error; the range-fitted"
        if cannot
        else "The paper's scaling reaches the paper's eigenvalue error here; the range-fitted"
    }
  scaling is the default (it is better in every variant) and `--scaling paper` keeps the paper's map.
* Adaptive against fixed averaging (fit scaling): {sum(fa["averaged_readings_per_pair"]):,.0f} against
  {sum(ff["averaged_readings_per_pair"]):,.0f} readings averaged in the power iterations per matrix, for eigenvalue
  errors {g(fa["eigval_error_mean"])} and {g(ff["eigval_error_mean"])}. The lab time hardly moves
  ({t_fa} against {t_ff} per matrix): programming every deflated matrix with {f4["n_average"]} readings
  averaged per ChiL reading costs far more than the products.
"""


def fig4_sizes(f4: dict, big: dict, signed: dict) -> str:
    sizes = sorted(list(f4["sizes"].values()) + list(big["sizes"].values()), key=lambda r: r["n"])
    head = (
        "n",
        "tiles",
        "matrices",
        "pairs",
        "eigvec error",
        "eigval error",
        "relative eigval error",
        "decomposition error",
        "numpy-product decomposition error",
        "readings",
        "lab time",
    )
    rows = [
        row(
            r["n"],
            r["tiles"],
            r["n_matrices"],
            r["n_pairs"],
            g(r["eigvec_error_mean"]),
            g(r["eigval_error_mean"]),
            g(r["eigval_relative_error_mean"]),
            g(r["decomposition_error_mean"]),
            g(r["digital_power_iteration"]["decomposition_error_mean"]),
            f"{r['cost']['readings']:,}",
            f"{r['cost']['lab_time_s']:,.0f} s",
        )
        for r in sizes
    ]
    b64 = big["sizes"]["64"]
    rel4, rel64 = g(sizes[0]["eigval_relative_error_mean"]), g(b64["eigval_relative_error_mean"])
    sg, sd = signed["sizes"]["4"], signed["sizes"]["4"]["digital_power_iteration"]
    ref = ", ".join(g(sd[k]) for k in ("eigvec_error_mean", "eigval_error_mean", "decomposition_error_mean"))
    return f"""### Larger matrices, tiled on the 4 x 4 bank

Same command for 4, 8 and 16; 64 x 64: {cmd(big)} (the first {b64["n_pairs"]} pairs only: a full
decomposition programs 64 deflated matrices of {b64["tiles"]} tiles each; the decomposition error needs every
pair). "relative" is |Delta lambda1| / |lambda1| (lambda1 is about n/2 for these matrices).
Readings and lab time are per matrix (per trial of the batched twin), programming included.

{table(head, rows)}

The eigenvector error stays small because the first pair of a non-negative matrix has a large gap.
The eigenvalue error grows with n about as lambda1 does (per element the programming error is the
same, and a length-n product sums n of them): the relative error goes from
{rel4} (4 x 4) to {rel64} (64 x 64). The decomposition error of the larger matrices is dominated by
the slowly converging later pairs: the numpy-product run of the same algorithm, with
the same iteration limit, has nearly the same error.

Signed matrices (entries in [-1, 1], {cmd(signed)}): eigenvector {g(sg["eigvec_error_mean"])},
eigenvalue {g(sg["eigval_error_mean"])}, decomposition {g(sg["decomposition_error_mean"])}; the numpy-product
reference has {ref}: |lambda1| = |lambda2| is frequent, and power iteration itself fails on some of these matrices.
"""
