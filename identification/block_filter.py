"""Zero-phase low-pass of a long signal fed in blocks, equal to ``data.lowpass`` on the whole.

``data.lowpass`` is ``scipy.signal.filtfilt`` (Butterworth, ``ba`` form, odd padding over
three cut-off periods). Its forward pass is causal, so a block version carries the
filter state from block to block and gives the same numbers. Its backward pass starts
at the end of the signal; here it starts ``lookahead`` samples after the last sample
emitted, from the filter's steady state, and the difference from the whole-signal pass
has decayed below round-off by then (``lookahead`` is where the filter's free response
falls below 1e-17 of its start). The first and last blocks reproduce filtfilt's
padding exactly, so the result equals ``lowpass`` everywhere, file edges included,
to round-off.

Memory: the channels times ``block + lookahead`` samples, whatever the signal length.
"""

from __future__ import annotations

import math

import numpy as np

FREE_RESPONSE_FLOOR = 1e-17  # relative size of the backward pass's start error when dropped


def filter_coefficients(rate: float, cutoff: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Butterworth low-pass ``(b, a)`` as in ``data.lowpass`` (rate, cutoff in Hz)."""
    import scipy.signal  # slow to import: only when filtering

    return scipy.signal.butter(order, cutoff, btype="low", fs=rate)


def pad_length(n_samples: int, rate: float, cutoff: float, order: int) -> int:
    """filtfilt's odd padding of ``data.lowpass``: three cut-off periods (samples)."""
    return min(n_samples - 1, max(3 * (order + 1), int(math.ceil(3 * rate / cutoff - 1e-6))))


def lookahead_length(b: np.ndarray, a: np.ndarray, limit: int = 10_000_000) -> int:
    """Samples after which the filter's free response is below ``FREE_RESPONSE_FLOOR``
    of its start: how far past a block the backward pass must begin."""
    import scipy.signal

    zi = scipy.signal.lfilter_zi(b, a)
    length = 1024
    while True:
        response = np.abs(scipy.signal.lfilter(b, a, np.zeros(length), zi=zi)[0])
        above = np.flatnonzero(response > FREE_RESPONSE_FLOOR * max(response[0], 1.0))
        last = int(above[-1]) + 1 if above.size else 0
        if last < length // 2 or length >= limit:
            return max(last, len(a))
        length *= 2


class BlockFiltFilt:
    """``data.lowpass`` along time of ``n_samples`` samples of ``n_channels`` channels,
    pushed in blocks of any length (``push``); each call returns the samples whose
    filtered value is final, as ``(first_index, values)`` with values (n, n_channels)."""

    def __init__(self, n_samples: int, n_channels: int, rate: float, cutoff: float,
                 order: int, block: int | None = None):
        import scipy.signal

        self._lfilter = scipy.signal.lfilter
        self.n_samples = int(n_samples)
        self.n_channels = int(n_channels)
        self.b, self.a = filter_coefficients(rate, cutoff, order)
        self.zi = scipy.signal.lfilter_zi(self.b, self.a)
        self.padlen = pad_length(self.n_samples, rate, cutoff, order)
        if self.n_samples <= self.padlen or self.n_samples < 2:
            raise ValueError(f"{self.n_samples} samples are too few to filter "
                             f"(padding {self.padlen})")
        self.lookahead = lookahead_length(self.b, self.a)
        self.block = int(block) if block else max(8 * self.lookahead, 4096)
        self._pushed = 0
        self._head: list[np.ndarray] = []  # inputs kept until the start padding can be made
        self._state: np.ndarray | None = None  # forward filter state (n_channels, order)
        self._tail = np.zeros((self.n_channels, 0))  # last padlen + 1 inputs (end padding)
        self._forward: list[np.ndarray] = []  # forward outputs not yet emitted
        self._n_forward = 0
        self._emitted = 0

    @property
    def done(self) -> bool:
        """True once every sample was pushed and emitted."""
        return self._emitted == self.n_samples

    def _run_forward(self, x: np.ndarray) -> np.ndarray:
        y, self._state = self._lfilter(self.b, self.a, x, axis=-1, zi=self._state)
        return y

    def push(self, x: np.ndarray) -> tuple[int, np.ndarray]:
        """Feed the next samples (n, n_channels); returns the newly final outputs (a view,
        valid until the next call). Fastest with Fortran-ordered blocks (each channel
        contiguous along time)."""
        pieces = self.push_pieces(x)
        if not pieces:
            return self._emitted, np.zeros((0, self.n_channels))
        if len(pieces) == 1:
            return pieces[0]
        return pieces[0][0], np.concatenate([values for _, values in pieces])

    def push_pieces(self, x: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """As ``push``, the outputs as consecutive pieces ``(first_index, values)`` (views,
        valid until the next call): no copy of the forward outputs into one array."""
        x = np.asarray(x, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise ValueError(f"expected blocks of shape (n, {self.n_channels}), got {x.shape}")
        if self._pushed + x.shape[0] > self.n_samples:
            raise ValueError(f"more than the {self.n_samples} samples announced")
        self._pushed += x.shape[0]
        xt = x.T
        if self._state is None:  # still collecting the first padlen + 1 samples
            self._head.append(xt)
            have = sum(h.shape[1] for h in self._head)
            if have < self.padlen + 1 and self._pushed < self.n_samples:
                return []
            xt = np.concatenate(self._head, axis=1)
            self._head = []
            start = 2.0 * xt[:, :1] - xt[:, self.padlen:0:-1]
            self._state = self.zi[None, :] * start[:, :1]
            self._run_forward(start)
        keep = self.padlen + 1
        self._tail = (xt[:, -keep:].copy() if xt.shape[1] >= keep
                      else np.concatenate([self._tail, xt], axis=1)[:, -keep:])
        if xt.shape[1]:
            self._forward.append(self._run_forward(xt))
            self._n_forward += xt.shape[1]
        if self._pushed == self.n_samples:
            return self._finish()
        if self._n_forward < self.block + self.lookahead:
            return []
        ready = self._n_forward - self.lookahead
        pieces = self._backward_pieces(self._forward, ready)
        self._forward = _last_columns(self._forward, self.lookahead)
        self._n_forward = self.lookahead
        return pieces

    def _backward_pieces(self, chunks: list[np.ndarray], count: int
                         ) -> list[tuple[int, np.ndarray]]:
        """The backward pass over the forward outputs ``chunks`` (one after the other,
        started at the end of the last from the steady state), chunk by chunk with the
        filter state carried over (lfilter's numbers on the whole, exactly); the outputs
        of the first ``count`` columns as pieces in time order."""
        pieces = []
        state = None
        position = sum(chunk.shape[1] for chunk in chunks)
        for chunk in reversed(chunks):
            reverse = chunk[:, ::-1]
            if state is None:
                state = self.zi[None, :] * reverse[:, :1]
            y, state = self._lfilter(self.b, self.a, reverse, axis=-1, zi=state)
            position -= chunk.shape[1]
            wanted = min(chunk.shape[1], count - position)
            if wanted > 0:  # (n, n_channels), channels contiguous along time
                pieces.append((self._emitted + position, y[:, ::-1][:, :wanted].T))
        pieces.reverse()
        self._emitted += count
        return pieces

    def _finish(self) -> list[tuple[int, np.ndarray]]:
        tail = self._tail
        end = 2.0 * tail[:, -1:] - tail[:, -2:-(self.padlen + 2):-1]
        n = self._n_forward
        chunks = [*self._forward, self._run_forward(end)]
        self._forward, self._n_forward = [], 0
        return self._backward_pieces(chunks, n)


def _last_columns(chunks: list[np.ndarray], count: int) -> list[np.ndarray]:
    """The last ``count`` columns of the chunks (views), as chunks."""
    out = []
    for chunk in reversed(chunks):
        if count <= 0:
            break
        take = min(count, chunk.shape[1])
        out.append(chunk[:, chunk.shape[1] - take:])
        count -= take
    return out[::-1]
