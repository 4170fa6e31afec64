"""The photonic neural network of Supplementary 9 (Fig. 5): a digital CNN whose convolution runs on the bank.

Network (exactly as Supplementary 9): 14 x 14 input -> convolution with four 2 x 2 kernels
(valid, stride 1: 4 x 13 x 13 = 676) -> ReLU -> fully connected 676 x 100 -> ReLU -> 100 x 10;
cross-entropy, Adam (lr 0.01), batch 128, 10 epochs, trained with PyTorch.

On the chip, the four kernels are the four rows of the 4 x 4 bank (row r = kernel r,
column j = pixel j of the 2 x 2 patch in row-major order). Every patch of every image is one
input vector (pixel intensities in [0, 1] as relative channel powers); the real kernel
weights use the linear scaling of :mod:`chil.apps.mvm`. Between batches of images the bank
is read with identity inputs and corrected by ChiL when its weights have drifted.
The kernel bias and the fully connected layers stay digital.

PyTorch is an optional extra (``pip install chil[pnn]``); it is imported inside the
functions that need it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from chil.apps.mvm import PhotonicMatrix
from chil.chip import Counters
from chil.control import DEFAULT_METHOD

__all__ = [
    "build_network",
    "train",
    "patches",
    "kernel_matrix",
    "digital_conv",
    "head_logits",
    "predict_digital",
    "PhotonicConv",
    "ConvRun",
    "confusion_matrix",
]

KERNEL = 2
IMAGE = 14
OUT = IMAGE - KERNEL + 1  # 13


def _torch():
    try:
        import torch
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("the photonic neural network needs PyTorch: pip install chil[pnn]") from e
    return torch


def build_network(*, seed: int = 0):
    """The Supplementary 9 network as a ``torch.nn.Sequential`` (index 0 is the convolution)."""
    torch = _torch()
    nn = torch.nn
    torch.manual_seed(seed)
    return nn.Sequential(
        nn.Conv2d(1, 4, KERNEL), nn.ReLU(), nn.Flatten(), nn.Linear(4 * OUT * OUT, 100), nn.ReLU(), nn.Linear(100, 10)
    )


def train(
    net, images14, labels, *, epochs: int = 10, batch_size: int = 128, lr: float = 0.01, seed: int = 0, threads: int = 1
) -> list[float]:
    """Adam + cross-entropy on (N, 14, 14) images in [0, 1]; returns the mean loss per epoch.

    ``threads``: PyTorch's intra-op threads. The float sums, and so the trained network, depend on it (1 and 2
    threads differ from the first batch, and after 10 epochs by a percent of test accuracy); the default of one
    thread gives the same network on every machine."""
    torch = _torch()
    torch.set_num_threads(threads)
    x = torch.as_tensor(np.asarray(images14, dtype=np.float32))[:, None]
    y = torch.as_tensor(np.asarray(labels, dtype=np.int64))
    gen = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    loss_fn = torch.nn.CrossEntropyLoss()
    losses = []
    net.train()
    for _ in range(epochs):
        order = torch.randperm(len(y), generator=gen)
        total = 0.0
        for i in range(0, len(y), batch_size):
            idx = order[i : i + batch_size]
            opt.zero_grad()
            loss = loss_fn(net(x[idx]), y[idx])
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(y))
    net.eval()
    return losses


def kernel_matrix(net) -> tuple[np.ndarray, np.ndarray]:
    """(W, bias): W (4, 4) with row r = kernel r flattened row-major; bias (4,)."""
    conv = net[0]
    w = conv.weight.detach().cpu().numpy().astype(float).reshape(conv.out_channels, -1)
    return w, conv.bias.detach().cpu().numpy().astype(float)


def patches(images14) -> np.ndarray:
    """All 2 x 2 patches, (N, 169, 4): patch (i, j) at index 13 i + j, pixels row-major."""
    x = np.asarray(images14, dtype=float)
    parts = [x[:, di : di + OUT, dj : dj + OUT] for di in range(KERNEL) for dj in range(KERNEL)]
    return np.stack(parts, axis=-1).reshape(len(x), OUT * OUT, KERNEL * KERNEL)


def digital_conv(w, bias, images14) -> np.ndarray:
    """The convolution in numpy (pre-activation), (N, 4, 13, 13)."""
    y = patches(images14) @ np.asarray(w).T + np.asarray(bias)
    return np.moveaxis(y, -1, 1).reshape(len(y), -1, OUT, OUT)


def head_logits(net, conv_out) -> np.ndarray:
    """ReLU and the two fully connected layers (digital) on conv outputs (N, 4, 13, 13)."""
    torch = _torch()
    with torch.no_grad():
        z = torch.as_tensor(np.asarray(conv_out, dtype=np.float32))
        return net[1:](z).numpy()


def predict_digital(net, images14) -> np.ndarray:
    """Class predictions of the all-digital network (PyTorch end to end)."""
    torch = _torch()
    with torch.no_grad():
        return net(torch.as_tensor(np.asarray(images14, dtype=np.float32))[:, None]).argmax(1).numpy()


def confusion_matrix(true, pred, *, n_classes: int = 10) -> np.ndarray:
    """Counts (true class, predicted class)."""
    m = np.zeros((n_classes, n_classes), dtype=int)
    np.add.at(m, (np.asarray(true), np.asarray(pred)), 1)
    return m


@dataclass(frozen=True)
class ConvRun:
    """Outputs of the photonic convolution over a set of images, with what it cost.

    states : (N, 2, rows, cols) measured weight error T_measured - T_target of the bank before and
    after the block of products that holds each image (the identity readings that bracket it);
    state_average : (N, 2) readings averaged in those; state_time : (N, 2) their lab times (s);
    n_average : (N,) readings averaged per product.
    """

    outputs: np.ndarray  # (N, 4, 13, 13) pre-activation, bias added
    counters: Counters  # products + monitoring + corrections
    monitor_bits: list  # measured precision at each monitoring
    corrections: int
    states: np.ndarray
    state_average: np.ndarray
    n_average: np.ndarray
    state_time: np.ndarray  # (N, 2) lab time (s) of those two readings


class PhotonicConv:
    """The convolution layer on a programmed bank.

    matrix : the kernels programmed as a :class:`PhotonicMatrix` (see :meth:`program`).
    monitor_every : images between identity-input readings; min_bits : correct (re-program from the
    present controls with ``matrix.method``) when the monitored precision falls below this;
    monitor_average : readings averaged per monitoring column.
    """

    def __init__(
        self,
        matrix: PhotonicMatrix,
        bias,
        *,
        model,
        monitor_every: int = 10,
        min_bits: float = 10.0,
        monitor_average: int | None = 10,
    ):
        if monitor_every < 1:
            raise ValueError(f"monitor_every must be >= 1 image, got {monitor_every}")
        if len(matrix.tiles) != 1:
            raise ValueError(f"the four 2 x 2 kernels need one 4 x 4 tile; this bank needs {len(matrix.tiles)}")
        self.matrix = matrix
        self.bias = np.asarray(bias, dtype=float)
        self.model = model
        self.monitor_every = int(monitor_every)
        self.min_bits = float(min_bits)
        self.monitor_average = monitor_average
        tile = matrix.tiles[0]
        # the bank's last measured state (error, averaging, lab time): the programming's final reading
        self.state = (
            np.asarray(tile.result.weights) - tile.target,
            matrix.program_average or 1,
            matrix.chip.counters.lab_time_s,
        )

    @classmethod
    def program(
        cls,
        chip,
        net,
        *,
        model,
        p0_mA2,
        t_range,
        n_average: int | None = None,
        program_average: int | None = None,
        method: str = DEFAULT_METHOD,
        scaling: str = "fit",
        **kw,
    ) -> PhotonicConv:
        """Program the network's four kernels on ``chip`` (a 4 x 4 bank) with ``method``.

        n_average : readings averaged per patch product; program_average : per programming reading.
        """
        w, bias = kernel_matrix(net)
        pm = PhotonicMatrix.program(
            chip,
            w,
            model=model,
            p0_mA2=p0_mA2,
            t_range=t_range,
            n_average=n_average,
            program_average=program_average,
            method=method,
            scaling=scaling,
        )
        return cls(pm, bias, model=model, **kw)

    @property
    def target(self) -> np.ndarray:
        return self.matrix.tiles[0].target

    @property
    def gain(self) -> float:
        return float(self.matrix.tiles[0].gain)

    def measure_image(self, patches_i, *, n_average=None) -> np.ndarray:
        """Conv pre-activations (4, 169) of one image from its patches (169, 4); dark patches cost nothing."""
        return (self.matrix.matmat(np.asarray(patches_i).T, n_average=n_average).T + self.bias).T

    def read_state(self, *, n_average: int | None = None, correct_below: float | None = None):
        """Identity reading of the bank: (error before, error after, averaging, bits, corrected).

        ``correct_below``: re-program (``matrix.method``, readings averaged ``n_average`` times) when the
        measured precision is below this; the state after is then the correction's last reading.
        """
        n_avg = self.monitor_average if n_average is None else n_average
        rep = self.matrix.monitor(
            model=self.model, min_bits=-np.inf if correct_below is None else correct_below, n_average=n_avg
        )
        before, after = rep["weights"][0] - self.target, rep["weights_after"][0] - self.target
        self.state = (after, n_avg or 1, self.matrix.chip.counters.lab_time_s)
        return before, after, n_avg or 1, float(np.min(rep["bits"][0])), bool(rep["corrected"])

    def __call__(self, images14) -> ConvRun:
        """Every patch of every image through the bank, in blocks of ``monitor_every`` images.

        After each block the bank is read with identity inputs (and corrected below ``min_bits``);
        that reading and the one before the block bracket the block's images (``ConvRun.states``).
        """
        chip = self.matrix.chip
        start = chip.counters.snapshot()
        p = patches(images14)
        n = len(p)
        out = np.empty((n, len(self.bias), OUT * OUT))
        states, s_avg, s_time = np.empty((n, 2) + self.target.shape), np.empty((n, 2)), np.empty((n, 2))
        bits, corrections = [], 0
        for s in range(0, n, self.monitor_every):
            block = slice(s, min(s + self.monitor_every, n))
            before, n_before, t_before = self.state
            for i in range(block.start, block.stop):
                out[i] = self.measure_image(p[i])
            t_end = chip.counters.lab_time_s  # the reading after the block starts now
            if block.stop < n:  # the paper's monitoring between blocks (with correction)
                end, _, n_end, b, corr = self.read_state(correct_below=self.min_bits)
                bits.append(b)
                corrections += corr
            else:  # closing reading: brackets the last block, no correction
                end, _, n_end, _, _ = self.read_state()
            states[block], s_avg[block], s_time[block] = np.stack([before, end]), (n_before, n_end), (t_before, t_end)
        outputs = out.reshape(n, -1, OUT, OUT)
        return ConvRun(
            outputs,
            chip.counters.since(start),
            bits,
            corrections,
            states,
            s_avg,
            np.full(n, self.matrix.n_average or 1),
            s_time,
        )
