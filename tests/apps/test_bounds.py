"""Error bounds of the photonic convolution propagated to the logits (chil.apps.bounds)."""

import numpy as np
import pytest

from chil.apps.bounds import Certificate, NetworkHead, logit_bounds, patch_weights, predicted_slack

R, Q, J, H, C = 4, 30, 4, 24, 5


def _head(rng):
    return NetworkHead(
        w1=rng.normal(0, 0.3, (H, R * Q)),
        b1=rng.normal(0, 0.1, H),
        w2=rng.normal(0, 0.5, (C, H)),
        b2=rng.normal(0, 0.1, C),
    )


def _scene(rng, n, *, sigma=2e-3, gain=3.0, drift=1e-3, n_state=10, n_prod=1, scale=1.0):
    """Exact conv outputs, a drifting bank error, noisy products and noisy bracket readings."""
    p = rng.uniform(0, 1, (n, Q, J)) * (rng.uniform(size=(n, Q, 1)) > 0.3)  # some dark patches
    sig = np.full((R, J), sigma)
    exact = rng.normal(0.2, 1.0, (n, R, Q)) * scale
    d_start = rng.normal(0, drift, (n, R, J))
    d_end = d_start + rng.normal(0, drift, (n, R, J))
    a = rng.uniform(0, 1, (n, 1, 1))  # where between the two readings the image was measured
    d_true = (1 - a) * d_start + a * d_end
    noise = rng.standard_normal((n, R, Q)) * np.sqrt(np.einsum("rj,nqj->nrq", sig**2, p**2) / n_prod)
    photonic = exact + gain * (np.einsum("nrj,nqj->nrq", d_true, p) + noise)
    states = np.stack([d_start, d_end], 1) + rng.normal(0, sigma / np.sqrt(n_state), (n, 2, R, J))
    return exact, photonic, p, states, sig, gain


def test_certified_inputs_are_predicted_exactly_and_the_bound_covers_every_rival(rng):
    head = _head(rng)
    exact, phot, p, states, sig, gain = _scene(rng, 400)
    cert = logit_bounds(head, phot, p, gain=gain, states=states, state_average=10, sigma_ring=sig, n_products=1)
    exact_pred = head.logits(exact).argmax(1)
    assert 0 < np.sum(~cert.certified) < len(exact)  # the scene has near-ties and clear cases
    np.testing.assert_array_equal(cert.predicted[cert.certified], exact_pred[cert.certified])
    # the actual change of the top-two margin never exceeds its bound
    lp, le = head.logits(phot), head.logits(exact)
    i = np.arange(len(lp))
    runner = np.argsort(lp, axis=1)[:, -2]
    change = np.abs((lp[i, cert.predicted] - lp[i, runner]) - (le[i, cert.predicted] - le[i, runner]))
    assert np.all(change <= cert.bound)
    assert np.all(cert.margin >= 0)


def test_an_optimistic_bound_would_certify_wrong_predictions(rng):
    """The scene is hard enough for the test above to fail with a bound that ignores the bank's error."""
    head = _head(rng)
    exact, phot, p, states, sig, gain = _scene(rng, 400, drift=4e-3)
    cert = logit_bounds(
        head,
        phot,
        p,
        gain=gain,
        states=np.zeros_like(states),
        state_average=10,
        sigma_ring=sig * 1e-3,
        n_products=1,
        kappa=0.5,
    )
    wrong = cert.certified & (cert.predicted != head.logits(exact).argmax(1))
    assert np.any(wrong)
    honest = logit_bounds(head, phot, p, gain=gain, states=states, state_average=10, sigma_ring=sig, n_products=1)
    assert not np.any(honest.certified & (honest.predicted != head.logits(exact).argmax(1)))


def test_more_averaging_tightens_the_bound(rng):
    head = _head(rng)
    exact, phot, p, states, sig, gain = _scene(rng, 50, drift=1e-5)
    kw = dict(gain=gain, states=states, sigma_ring=sig)
    loose = logit_bounds(head, phot, p, state_average=10, n_products=1, **kw)
    tight = logit_bounds(head, phot, p, state_average=1000, n_products=100, **kw)
    assert np.all(tight.bound < loose.bound)
    assert np.sum(tight.certified) >= np.sum(loose.certified)


def test_predicted_slack_grows_with_averaging_and_is_exact_at_the_present_averaging(rng):
    head = _head(rng)
    _, phot, p, states, sig, gain = _scene(rng, 30)
    cert = logit_bounds(head, phot, p, gain=gain, states=states, state_average=10, sigma_ring=sig, n_products=1)
    same = predicted_slack(cert, n_now=1, n_new=1)
    np.testing.assert_allclose(same, cert.slack, atol=1e-9)
    assert np.all(predicted_slack(cert, n_now=1, n_new=16, state_factor=0.1) >= same - 1e-12)


def test_patch_weights_vanish_on_dark_patches(rng):
    head = _head(rng)
    _, phot, p, states, sig, gain = _scene(rng, 3)
    p[0, :5] = 0.0
    cert = logit_bounds(head, phot, p, gain=gain, states=states, state_average=10, sigma_ring=sig, n_products=1)
    w = patch_weights(head, phot[0], p[0], rival=int(cert.parts["rival"][0]), sigma_ring=sig, gain=gain)
    assert w.shape == (Q,) and np.all(w[:5] == 0) and np.all(w >= 0)


def test_shapes_are_checked(rng):
    head = _head(rng)
    _, phot, p, states, sig, gain = _scene(rng, 4)
    with pytest.raises(ValueError, match="shapes do not match"):
        logit_bounds(head, phot, p[:3], gain=gain, states=states, state_average=10, sigma_ring=sig, n_products=1)
    assert isinstance(
        logit_bounds(
            head, phot, p, gain=gain, states=states, state_average=10, sigma_ring=sig, n_products=np.ones((4, Q))
        ),
        Certificate,
    )


def test_reading_noise_matches_the_twin_relative_noise(paper_prepared):
    from chil.apps.bounds import reading_noise
    from chil.experiments.pipeline import trial_chip

    chip = trial_chip(paper_prepared, 1, seed=41)  # at the initialisation controls
    sigma = reading_noise(chip, repeats=64)
    expected = chip.params.relative_power_noise * chip.true_weights()  # twin-only ground truth
    ratio = np.median(sigma / expected)
    assert 0.9 < ratio < 1.8  # an upper confidence estimate, not far above the truth
    assert chip.counters.readings >= 64 * chip.cols
