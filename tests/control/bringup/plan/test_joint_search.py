"""Joint reachability and the channel search: controls that give every ring its target with its row's others at
theirs (checked against the twin's own weights), tails against a ring-by-ring product, spacing that follows
from the rings' dips, arrangements on the FSR circle."""

import numpy as np

import catalogue
from chil.control.bringup.plan.joint_search import Effort, RingModel, diverse, search, unwrap
from chil.control.bringup.plan.reach import AiryRings, FractionHeater, row_tails, solve_targets, target_corners
from chil.experiments.physics_limit import true_chip


def test_row_tails_are_the_product_of_the_other_rings_of_the_row():
    rng = np.random.default_rng(1)
    rings = AiryRings.lorentzian(
        lambda0_nm=1543 + rng.normal(size=(3, 4)), fsr_nm=4.5 + 0.01 * rng.normal(size=(3, 4)), depth=0.95, fwhm_nm=0.15
    )
    lam = np.array([[1542.0, 1542.7, 1543.4, 1544.1]])
    res = lam[:, None, :] + 0.3 * rng.normal(size=(5, 3, 4))
    got = row_tails(rings, lam, res)
    want = np.ones((5, 3, 4))
    for i in range(3):
        for j in range(4):
            for k in range(4):
                if k != j:
                    want[:, i, j] *= rings.transmission(lam[0, j] - res[:, i, k], (i, k))
    np.testing.assert_allclose(got, want, rtol=1e-9)  # phases of ~1e3 rad: 1e-13 rad each


def test_solved_controls_give_every_ring_its_target_on_the_twin():
    chip = catalogue.make("paper-spread")
    truth = true_chip(chip)
    m = truth.model
    lam = chip.channel_wavelengths_nm + 0.7  # every ring on its left branch here
    cfg = target_corners(4, 0.05, 0.9)
    sol = solve_targets(m.rings, m.heater, lam[None], cfg)
    ok = np.all(sol.ok[0], axis=(1, 2))
    assert np.sum(ok) >= 12  # most configurations reachable at these channels
    w = truth.weights(sol.p_mA2[0][ok], lam)  # the twin's own weights at the solved controls
    np.testing.assert_allclose(w, np.broadcast_to(cfg[ok][:, None, :], w.shape), atol=3e-4)


def _pair(spacing_nm: float):
    """Two rings of one row, each on its own channel, identical dips."""
    rings = AiryRings.lorentzian(lambda0_nm=[[1550.0, 1550.0 + spacing_nm]], fsr_nm=20.0, depth=0.98, fwhm_nm=0.15)
    heater = FractionHeater(shift_per_mA2_nm=np.full((1, 2), 0.025), crosstalk=0.0, p_max_mA2=100.0)
    return rings, heater


def test_two_rings_too_close_for_the_top_target_together_are_found_out():
    cfg = np.array([[0.9, 0.9], [0.05, 0.9], [0.9, 0.05]])
    for spacing, both in ((0.45, False), (1.2, True)):
        rings, heater = _pair(spacing)
        lam = np.array([[1551.0, 1551.0 + spacing]])
        sol = solve_targets(rings, heater, lam, cfg, branch=-1.0)
        assert (
            bool(np.all(sol.ok[0, 0])) is both
        )  # both at the top, left branch: the second's dip on the first's channel
        assert np.all(sol.ok[0, 1:])  # one at the top, the other on its laser: reachable either way


def test_the_search_spaces_the_channels_as_the_dips_need_and_stays_in_the_lasers_range():
    rings, heater = _pair(0.3)  # rings 0.3 nm apart: channels at that spacing cannot both reach the top
    model = RingModel(
        rings=rings,
        heater=heater,
        heater_ohm=np.full((1, 2), 380.0),
        budget_mW=1e3,
        laser_range_nm=(1540.0, 1560.0),
        crosstalk_bound_nm=np.zeros((1, 2)),
    )
    found = search(model, (0.05, 0.9), effort=Effort(beam=50, per_column=40, checked=12), step_nm=0.02, natural=True)
    assert found is not None and found.failing == 0
    lam = found.channels_nm
    assert 1540 <= lam[0] < lam[1] <= 1560 and lam[1] - lam[0] > 0.6


def test_arrangements_are_unwrapped_into_increasing_channels_and_listed_round_robin():
    rings = AiryRings.lorentzian(lambda0_nm=np.full((1, 3), 1550.0), fsr_nm=20.0, depth=0.98, fwhm_nm=0.15)
    model = RingModel(rings, None, np.ones((1, 3)), 1e3, (0.0, 2e3), np.zeros((1, 3)))
    states = np.array([[1550.0, 1549.0, 1552.0], [1550.0, 1549.1, 1552.0], [1550.0, 1552.0, 1549.0]])
    lam = unwrap(model, states)
    assert np.all(np.diff(lam, axis=1) > 0) and lam[0, 1] - 1549.0 == 20.0  # moved by one FSR
    order = diverse(states, 20.0)
    np.testing.assert_array_equal(order[:2], states[[0, 2]])  # the best of each cyclic order first


def test_corner_configurations():
    assert target_corners(3, 0.1, 0.8).shape == (8, 3)
    big = target_corners(8, 0.1, 0.8)
    assert {tuple(r) for r in big} >= {(0.1,) * 8, (0.8,) * 8}
