"""Physics invariants of the ring and crosstalk primitives."""

import numpy as np
import pytest

from chil.physics import ring
from chil.physics.thermal import crosstalk_kernel, crosstalk_matrix, fit_crosstalk_kernel
from chil.twin import paper_4x4
from chil.twin.layout import ring_positions_um


@pytest.fixture
def ring_args():
    a = ring.round_trip_amplitude(loss_dB_per_cm=3.0, radius_um=20.0)
    fsr = ring.fsr_nm(wavelength_nm=1542.2, group_index=4.2, radius_um=20.0)
    r = ring.self_coupling_for_q(q_loaded=1e4, wavelength_nm=1542.2, fsr_nm=fsr, a=a)
    return dict(r1=r, r2=r, a=a), fsr


def test_through_plus_drop_never_exceeds_one(ring_args):
    args, _ = ring_args
    phi = np.linspace(-np.pi, np.pi, 2001)
    total = ring.through_power(phi=phi, **args) + ring.drop_power(phi=phi, **args)
    assert np.all(total <= 1 + 1e-12)
    assert np.min(total) < 0.99  # the ring is lossy: some power is lost at resonance


def test_lossless_ring_conserves_power():
    phi = np.linspace(-3, 3, 101)
    total = ring.through_power(r1=0.9, r2=0.95, a=1.0, phi=phi) + ring.drop_power(r1=0.9, r2=0.95, a=1.0, phi=phi)
    np.testing.assert_allclose(total, 1.0, atol=1e-12)


def test_transmission_is_periodic_in_the_fsr(ring_args):
    args, fsr = ring_args
    wl = np.linspace(1541.0, 1543.0, 301)
    phi = ring.round_trip_phase(wavelength_nm=wl, resonance_nm=1542.0, fsr_nm=fsr)
    phi_next = ring.round_trip_phase(wavelength_nm=wl + fsr, resonance_nm=1542.0, fsr_nm=fsr)
    np.testing.assert_allclose(
        ring.through_power(phi=phi, **args), ring.through_power(phi=phi_next, **args), atol=1e-12
    )


def test_fsr_of_the_paper_ring():
    fsr = ring.fsr_nm(wavelength_nm=1542.2, group_index=4.2, radius_um=20.0)
    assert fsr == pytest.approx(1542.2**2 / (4.2 * 2 * np.pi * 20e3))
    assert 4.0 < fsr < 5.0


def test_self_coupling_reproduces_the_requested_q(ring_args):
    args, fsr = ring_args
    q = ring.loaded_q(wavelength_nm=1542.2, fsr_nm=fsr, **args)
    assert q == pytest.approx(1e4, rel=1e-9)


def test_q_above_intrinsic_limit_is_refused():
    with pytest.raises(ValueError, match="intrinsic Q"):
        ring.self_coupling_for_q(q_loaded=1e7, wavelength_nm=1550.0, fsr_nm=4.5, a=0.99)


def test_crosstalk_kernel_fits_the_cited_points():
    p = paper_4x4()
    f = crosstalk_kernel(
        distance_um=np.array([30.0, 60.0, 90.0]),
        short_fraction=p.crosstalk_short_fraction,
        short_length_um=p.crosstalk_short_length_um,
        floor_fraction=p.crosstalk_floor_fraction,
        floor_length_um=p.crosstalk_floor_length_um,
    )
    np.testing.assert_allclose(f, [0.018, 0.011, 0.008], rtol=0.01)
    fit = fit_crosstalk_kernel(distance_um=[30, 60, 90], fraction=[0.018, 0.011, 0.008], floor_length_um=1000.0)
    assert fit["short_length_um"] == pytest.approx(p.crosstalk_short_length_um, rel=0.01)


def test_crosstalk_matrix_symmetric_unit_diagonal_decaying():
    pos = ring_positions_um(rows=4, cols=4, pitch_x_um=50.0, pitch_y_um=60.0)
    x = crosstalk_matrix(
        positions_um=pos, short_fraction=0.028, short_length_um=34.0, floor_fraction=0.0066, floor_length_um=1000.0
    )
    np.testing.assert_allclose(x, x.T)
    np.testing.assert_allclose(np.diag(x), 1.0)
    d = np.linalg.norm(pos - pos[0], axis=1)[1:]
    order = np.argsort(d)
    assert np.all(np.diff(x[0, 1:][order]) <= 1e-15)  # farther heaters couple less
    assert np.all(x[~np.eye(16, dtype=bool)] < 0.05)
