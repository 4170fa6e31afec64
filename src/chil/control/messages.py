"""The one-paragraph message of a programming result: status, flagged rings, what to do next."""

from __future__ import annotations

import numpy as np

from chil.metrics import bits_from_rmse

__all__ = ["compose_message"]


def _flagged_text(res) -> str:
    items = list(res.flagged_rings.items())
    text = f"; {len(items)} ring(s) flagged: " + "; ".join(
        f"{tuple(int(i) for i in ring)} {reason.split(':')[0]}" for ring, reason in items[:8]
    )
    if len(items) > 8:
        text += f"; ... ({len(items) - 8} more)"
    ok = np.asarray(res.healthy) & np.isfinite(res.weights) if res.healthy is not None else np.isfinite(res.weights)
    if np.any(ok):
        bits = float(bits_from_rmse(np.sqrt(np.mean((res.weights[ok] - np.asarray(res.target)[ok]) ** 2))))
        text += f"; healthy rings: {bits:.2f} bit"
    return text


def _reason_text(res) -> str:
    """Why the loop stopped, in words: the stop rule's parameters where they say more."""
    why = res.stop_reason
    opts = res.options
    if why.name == "NO_PROGRESS" and "patience" in opts:
        return f"{why.value} (no {100 * opts.get('min_improvement', 0.02):g} % RMSE gain in the last iterates)"
    if why.name == "TARGET_REACHED" and opts.get("target_bits") is not None:
        tb, margin = opts["target_bits"], opts.get("margin_bits", 0.0)
        text = f"{why.value}: an iterate measured {tb + margin:g} bit ({tb:g} bit asked for, {margin:g} bit margin)"
        return text if res.reached else text + "; the verification reading fell below it with no iterations left"
    if why.name == "MAX_ITERATIONS" and "max_iterations" in opts:
        return f"{why.value} ({opts['max_iterations']} iterations)"
    return why.value


def _suspects(res, config) -> list:
    """Trials in which at least half of the rings missed their targets at once (a common-mode sign)."""
    missed = np.abs(np.asarray(res.weights) - np.asarray(res.target)) > config.unreached_error
    n = missed.shape[-1] * missed.shape[-2]
    count = np.sum(missed, axis=(-2, -1))
    return [(tuple(int(i) for i in idx), int(count[tuple(idx)]), n) for idx in np.argwhere(count >= max(2, n / 2))]


def compose_message(res, config) -> str:
    """Outcome and stop reason (with the share of trials that reached the requested precision), infeasible and
    flagged rings, common-mode events. The first words say whether the caller got what was asked."""
    to = res.trial_outcome or (res.outcome,)
    n_ok = int(np.sum(res.reached_per_trial()))
    asked = f"{res.requested_bits:g} bit"
    if len(to) == 1:
        head = f"{'reached' if res.reached else 'not reached'}: {res.bits:.2f} bit measured, {asked} requested"
    else:
        head = f"{n_ok}/{len(to)} trials reached the requested {asked} ({res.bits:.2f} bit measured over all)"
    if res.outcome.name in ("INFEASIBLE", "FAULT"):
        head += f"; {res.outcome.value}"
    message = f"{head}; {_reason_text(res)}"
    if res.infeasible:
        message += f"; {len(res.infeasible)} ring(s) cannot reach their targets within the limits: " + ", ".join(
            f"{tuple(int(i) for i in d['index'])} {d['reason']}" for d in res.infeasible[:8]
        )
    if res.flagged_rings:
        message += _flagged_text(res)
    stalled = res.stop_reason.name in ("NO_PROGRESS", "MAX_ITERATIONS")
    suspects = _suspects(res, config) if res.outcome.name == "INFEASIBLE" or stalled else []
    if suspects:
        trial, n_missed, n = suspects[0]
        where = f"trial {trial}" if trial else "the bank"
        more = f" (and {len(suspects) - 1} more trial(s))" if len(suspects) > 1 else ""
        message += (
            f"; common-mode change suspected: {n_missed} of {n} rings of {where}{more} missed their "
            "targets at once, more likely one coupling loss, laser-power or temperature step than "
            "independent ring faults; re-align or re-normalise and rerun"
        )
    if res.common_mode:
        trials = sorted({trial for _, trial, _, _ in res.common_mode})
        k, trial, factor, cols = res.common_mode[0]
        where = f" in trial {trial}" if trial else ""
        more = f" (common-mode events in {len(trials)} trials)" if len(trials) > 1 else ""
        message += (
            f"; common-mode change at iteration {k}{where}: readings of channel(s) {list(cols)} "
            f"x{factor:.3f} ({10 * np.log10(factor):+.2f} dB, e.g. coupling loss or laser power step), "
            f"readings renormalised{more}"
        )
    return message
