"""Zero-phase low-pass of a long signal fed in blocks, equal to ``data.lowpass`` on the whole.

``data.lowpass`` is ``scipy.signal.sosfiltfilt`` (Butterworth as second-order sections,
odd padding over three cut-off periods). Its forward pass is causal, so a block version
carries the filter state from block to block. Its backward pass starts at the end of the
signal; here it starts ``lookahead`` samples after the last sample emitted, from the
filter's steady state, and the difference from the whole-signal pass has decayed below
round-off by then (``lookahead`` is where the filter's free response falls below 1e-17 of
its start). The first and last blocks reproduce the padding exactly, so the result equals
``lowpass`` everywhere, file edges included, to round-off.

Two versions:

- ``BlockFiltFilt``: every sample, with ``scipy.signal.sosfilt`` (per-channel recursion;
  the forward pass is sosfiltfilt's own numbers bit for bit). For signals that are
  differentiated afterwards (positions), where round-off is amplified.
- ``SampledFiltFilt``: only the samples of a ``range(start, stop, step)`` (the trimmed,
  decimated rows), for many channels at once: the two passes over blocks of ``span``
  samples are linear maps of (forward state, backward state, inputs), applied to all
  channels with matrix products (``block_maps``); only the states at block boundaries
  are carried (one small recursion per block) and only the kept outputs are formed.
  The numbers equal sosfiltfilt's to round-off (the second-order sections keep the
  states well conditioned, unlike the ``ba`` form's).

Memory: the channels times ``block + lookahead`` samples, whatever the signal length.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

FREE_RESPONSE_FLOOR = 1e-17  # relative size of the backward pass's start error when dropped
SPAN_SAMPLES = 256  # about this many samples per block of SampledFiltFilt's products
MAX_ROWS_PER_SPAN = 16  # at most this many kept rows per block (their outputs cost)


def filter_sections(rate: float, cutoff: float, order: int) -> np.ndarray:
    """Butterworth low-pass as second-order sections, (n_sections, 6), as in
    ``data.lowpass`` (rate, cutoff in Hz); a fresh copy of the cached design."""
    return _sections(float(rate), float(cutoff), int(order)).copy()


@functools.lru_cache(maxsize=64)
def _sections(rate: float, cutoff: float, order: int) -> np.ndarray:
    import scipy.signal  # slow to import: only when filtering

    return scipy.signal.butter(order, cutoff, btype="low", fs=rate, output="sos")


def pad_length(n_samples: int, rate: float, cutoff: float, order: int) -> int:
    """The odd padding of ``data.lowpass``: three cut-off periods (samples)."""
    return min(n_samples - 1, max(3 * (order + 1), int(math.ceil(3 * rate / cutoff - 1e-6))))


def steady_state(sos: np.ndarray) -> np.ndarray:
    """The sections' states for a unit constant input (``sosfilt_zi``), (n_sections, 2)."""
    import scipy.signal

    return scipy.signal.sosfilt_zi(sos)


def lookahead_length(sos: np.ndarray, limit: int = 10_000_000) -> int:
    """Samples after which the filter's free response is below ``FREE_RESPONSE_FLOOR``
    of its start: how far past a block the backward pass must begin."""
    import scipy.signal

    zi = steady_state(sos)
    length = 1024
    while True:
        response = np.abs(scipy.signal.sosfilt(sos, np.zeros(length), zi=zi)[0])
        above = np.flatnonzero(response > FREE_RESPONSE_FLOOR * max(response[0], 1.0))
        last = int(above[-1]) + 1 if above.size else 0
        if last < length // 2 or length >= limit:
            return max(last, 2 * sos.shape[0] + 1)
        length *= 2


def _sections_state(z: np.ndarray, n_sections: int) -> np.ndarray:
    """Flat states (channels, 2 n_sections) as sosfilt's ``zi`` (n_sections, channels, 2)."""
    return z.reshape(z.shape[0], n_sections, 2).transpose(1, 0, 2)


def _flat_state(zi: np.ndarray) -> np.ndarray:
    """sosfilt's states (n_sections, channels, 2) as flat states (channels, 2 n_sections)."""
    return zi.transpose(1, 0, 2).reshape(zi.shape[1], -1)


class BlockFiltFilt:
    """``data.lowpass`` along time of ``n_samples`` samples of ``n_channels`` channels,
    pushed in blocks of any length (``push``); each call returns the samples whose
    filtered value is final, as ``(first_index, values)`` with values (n, n_channels)."""

    def __init__(self, n_samples: int, n_channels: int, rate: float, cutoff: float,
                 order: int, block: int | None = None):
        import scipy.signal

        self._sosfilt = scipy.signal.sosfilt
        self.n_samples = int(n_samples)
        self.n_channels = int(n_channels)
        self.sos = filter_sections(rate, cutoff, order)
        self.zi = steady_state(self.sos)
        self.padlen = pad_length(self.n_samples, rate, cutoff, order)
        if self.n_samples <= self.padlen or self.n_samples < 2:
            raise ValueError(f"{self.n_samples} samples are too few to filter "
                             f"(padding {self.padlen})")
        self.lookahead = lookahead_length(self.sos)
        self.block = int(block) if block else max(8 * self.lookahead, 4096)
        self._pushed = 0
        self._head: list[np.ndarray] = []  # inputs kept until the start padding can be made
        self._state: np.ndarray | None = None  # forward state (n_sections, n_channels, 2)
        self._tail = np.zeros((self.n_channels, 0))  # last padlen + 1 inputs (end padding)
        self._forward: list[np.ndarray] = []  # forward outputs not yet emitted
        self._n_forward = 0
        self._emitted = 0

    @property
    def done(self) -> bool:
        """True once every sample was pushed and emitted."""
        return self._emitted == self.n_samples

    def _steady(self, x0: np.ndarray) -> np.ndarray:
        """The states at rest for inputs ``x0`` (n_channels,)."""
        return self.zi[:, None, :] * x0[None, :, None]

    def _run_forward(self, x: np.ndarray) -> np.ndarray:
        y, self._state = self._sosfilt(self.sos, x, axis=-1, zi=self._state)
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
        xt = _checked_block(self, x)
        if self._state is None:  # still collecting the first padlen + 1 samples
            xt = _first_samples(self, xt)
            if xt is None:
                return []
            start = 2.0 * xt[:, :1] - xt[:, self.padlen:0:-1]
            self._state = self._steady(start[:, 0])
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
        filter state carried over (sosfilt's numbers on the whole, exactly); the outputs
        of the first ``count`` columns as pieces in time order."""
        pieces = []
        state = None
        position = sum(chunk.shape[1] for chunk in chunks)
        for chunk in reversed(chunks):
            reverse = chunk[:, ::-1]
            if state is None:
                state = self._steady(reverse[:, 0])
            y, state = self._sosfilt(self.sos, reverse, axis=-1, zi=state)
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


def _first_samples(filt: Any, xt: np.ndarray) -> np.ndarray | None:
    """The block ``xt`` (channels, samples) added to the filter's first samples; all of
    them (and the store emptied) once the padding can be built (padlen + 1 samples, or
    the whole signal), else None."""
    filt._head.append(xt)
    have = sum(h.shape[1] for h in filt._head)
    if have < filt.padlen + 1 and filt._pushed < filt.n_samples:
        return None
    xt = np.concatenate(filt._head, axis=1)
    filt._head = []
    return xt


def _checked_block(filt: BlockFiltFilt | SampledFiltFilt, x: np.ndarray) -> np.ndarray:
    """``x`` (n, n_channels) as (n_channels, n), checked against what ``filt`` expects."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != filt.n_channels:
        raise ValueError(f"expected blocks of shape (n, {filt.n_channels}), got {x.shape}")
    if filt._pushed + x.shape[0] > filt.n_samples:
        raise ValueError(f"more than the {filt.n_samples} samples announced")
    filt._pushed += x.shape[0]
    return x.T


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


# ---------------------------------------------------------------- kept samples only


@dataclass(frozen=True)
class BlockMaps:
    """Both passes over one block of ``span`` samples as linear maps (transposed, to
    multiply row vectors of channels): with ``f`` the forward state at the block's first
    sample, ``b`` the backward state entering at its last, ``x`` the inputs and
    ``p = x @ inputs`` (columns ``[0, s)``, ``[s, 2 s)``, ``[2 s, 2 s + r)``, ``2 s + r``):

    - forward state after the block: ``f @ forward + p[:s]``,
    - backward state leaving at its first sample: ``b @ backward + f @ coupling
      + p[s:2s]``,
    - outputs at the block's samples ``0, step, ..`` (r of them): ``b @ out_backward
      + f @ out_forward + p[2s:2s+r]``,
    - forward output at its last sample: ``f @ last_forward + p[2s+r]``.
    """

    span: int
    step: int
    forward: np.ndarray  # (s, s)
    backward: np.ndarray  # (s, s)
    coupling: np.ndarray  # (s, s)
    inputs: np.ndarray  # (span, 2 s + r + 1)
    out_backward: np.ndarray  # (s, r)
    out_forward: np.ndarray  # (s, r)
    last_forward: np.ndarray  # (s,)


@lru_cache(maxsize=16)
def _block_maps_cached(sos_bytes: bytes, n_sections: int, span: int, step: int) -> BlockMaps:
    import scipy.signal

    sos = np.frombuffer(sos_bytes).reshape(n_sections, 6).copy()
    s = 2 * n_sections
    basis = np.eye(2 * s + span)  # one row per unit forward state, backward state, input
    f_in, b_in, x = basis[:, :s], basis[:, s:2 * s], basis[:, 2 * s:]
    forward, f_out = scipy.signal.sosfilt(sos, x, axis=-1, zi=_sections_state(f_in, n_sections))
    back, b_out = scipy.signal.sosfilt(sos, forward[:, ::-1], axis=-1,
                                       zi=_sections_state(b_in, n_sections))
    f_out, b_out = _flat_state(f_out), _flat_state(b_out)
    outputs = back[:, ::-1][:, ::step]
    last = forward[:, -1]
    inputs = np.hstack([f_out[2 * s:], b_out[2 * s:], outputs[2 * s:], last[2 * s:, None]])
    return BlockMaps(span, step, forward=f_out[:s], backward=b_out[s:2 * s],
                     coupling=b_out[:s], inputs=np.ascontiguousarray(inputs),
                     out_backward=outputs[s:2 * s], out_forward=outputs[:s],
                     last_forward=last[:s])


def block_maps(sos: np.ndarray, span: int, step: int) -> BlockMaps:
    """``BlockMaps`` of the filter ``sos`` over ``span`` samples, outputs every ``step``
    (computed by running sosfilt on unit states and inputs: its own numbers)."""
    sos = np.ascontiguousarray(sos, dtype=float)
    return _block_maps_cached(sos.tobytes(), sos.shape[0], int(span), int(step))


class SampledFiltFilt:
    """``data.lowpass`` of ``n_samples`` samples of ``n_channels`` channels at the samples
    ``rows`` (a ``range`` with step >= 1) only, pushed in blocks of any length; ``push``
    returns the newly final rows as pieces ``(k, values)``: values (m, n_channels) are
    the filtered rows ``rows[k], .., rows[k + m - 1]``.

    The samples from the rows' grid on are cut into blocks of ``span`` (a multiple of
    the step); each block's inputs are reduced at once to ``p = x @ maps.inputs``
    (``BlockMaps``) and the forward state carried; every ``block`` samples the backward
    pass runs over the blocks from ``lookahead`` after the last row to emit, from the
    steady state, and forms the rows."""

    def __init__(self, n_samples: int, n_channels: int, rate: float, cutoff: float,
                 order: int, rows: range, block: int | None = None):
        import scipy.signal

        self._sosfilt = scipy.signal.sosfilt
        self.n_samples = int(n_samples)
        self.n_channels = int(n_channels)
        self.sos = filter_sections(rate, cutoff, order)
        self.n_sections = self.sos.shape[0]
        self.zi = steady_state(self.sos).reshape(-1)  # flat (2 n_sections,)
        self.padlen = pad_length(self.n_samples, rate, cutoff, order)
        if self.n_samples <= self.padlen or self.n_samples < 2:
            raise ValueError(f"{self.n_samples} samples are too few to filter "
                             f"(padding {self.padlen})")
        if rows.step < 1 or rows.start < 0 or rows.stop > self.n_samples:
            raise ValueError(f"rows {rows} are not increasing rows of the "
                             f"{self.n_samples} samples")
        self.rows = rows
        step = rows.step
        self.span = step * min(max(1, round(SPAN_SAMPLES / step)), MAX_ROWS_PER_SPAN)
        self.maps = block_maps(self.sos, self.span, step)
        self.lookahead = -(-lookahead_length(self.sos) // self.span) * self.span
        block = int(block) if block else max(8 * self.lookahead, 4096)
        self.block = -(-block // self.span) * self.span
        self._pushed = 0
        self._head: list[np.ndarray] = []  # inputs until the start padding can be made
        self._tail = np.zeros((self.n_channels, 0))  # last padlen + 1 inputs (end padding)
        self._state: np.ndarray | None = None  # forward state (n_channels, s) before _partial
        self._before_grid = rows.start % step  # samples before the first block
        self._partial = np.zeros((self.n_channels, 0))  # inputs not yet in a whole block
        self._partial_start = self._before_grid  # its first sample
        self._products: list[np.ndarray] = []  # (k, n_channels, q) per pushed run of blocks
        self._starts: list[np.ndarray] = []  # forward states at those blocks' first samples
        self._n_blocks = 0
        self._blocks_start = self._before_grid  # first sample of the first pending block
        self._emitted = 0  # samples whose rows are emitted
        self._done = False

    @property
    def done(self) -> bool:
        """True once every sample was pushed and every row emitted."""
        return self._done

    def _forward_state(self, z: np.ndarray, x: np.ndarray) -> np.ndarray:
        """The forward state after inputs ``x`` (n_channels, m) from state ``z``."""
        if not x.shape[1]:
            return z
        _, zf = self._sosfilt(self.sos, x, axis=-1, zi=_sections_state(z, self.n_sections))
        return _flat_state(zf)

    def push(self, x: np.ndarray) -> list[tuple[int, np.ndarray]]:
        """Feed the next samples (n, n_channels); returns the rows now final as pieces
        ``(k, values)`` in order (fastest with Fortran-ordered blocks)."""
        xt = _checked_block(self, x)
        if self._state is None:
            xt = _first_samples(self, xt)
            if xt is None:
                return []
            start = 2.0 * xt[:, :1] - xt[:, self.padlen:0:-1]
            self._state = self._forward_state(start[:, :1] * self.zi[None, :], start)
        keep = self.padlen + 1
        self._tail = (xt[:, -keep:].copy() if xt.shape[1] >= keep
                      else np.concatenate([self._tail, xt], axis=1)[:, -keep:])
        if self._before_grid:
            h = min(self._before_grid, xt.shape[1])
            self._state = self._forward_state(self._state, xt[:, :h])
            self._before_grid -= h
            xt = xt[:, h:]
        self._consume(xt)
        if self._pushed == self.n_samples:
            return self._finish()
        if self._n_blocks * self.span < self.block + self.lookahead:
            return []
        return self._backward(final=False)

    def _consume(self, xt: np.ndarray) -> None:
        """Cut the inputs (n_channels, m) into whole blocks (reduced, the forward state
        carried over them) and keep the rest in ``_partial``."""
        span = self.span
        if self._partial.shape[1]:
            need = span - self._partial.shape[1]
            if xt.shape[1] < need:
                self._partial = np.concatenate([self._partial, xt], axis=1)
                return
            self._add_blocks(np.concatenate([self._partial, xt[:, :need]], axis=1))
            xt = xt[:, need:]
        whole = xt.shape[1] // span * span
        if whole:
            self._add_blocks(xt[:, :whole])
        self._partial = xt[:, whole:].copy()
        self._partial_start = self._blocks_start + self._n_blocks * span

    def _add_blocks(self, x: np.ndarray) -> None:
        """Reduce whole blocks of inputs (n_channels, k span) and carry the forward state."""
        c, s, maps = self.n_channels, 2 * self.n_sections, self.maps
        k = x.shape[1] // self.span
        # (k, c, q): one product per block, the channels' inputs read in place
        products = np.matmul(x.reshape(c, k, self.span).transpose(1, 0, 2), maps.inputs)
        starts = np.empty((k + 1, c, s))
        starts[0] = self._state
        for i in range(k):
            np.matmul(starts[i], maps.forward, out=starts[i + 1])
            starts[i + 1] += products[i, :, :s]
        self._state = starts[k].copy()
        self._products.append(products)
        self._starts.append(starts[:k])
        self._n_blocks += k

    def _backward(self, final: bool, b_top: np.ndarray | None = None
                  ) -> list[tuple[int, np.ndarray]]:
        """The backward pass over the pending blocks, from ``b_top`` (final) or from the
        steady state at the last block's end; emits the rows of all blocks (final) or of
        all but the last ``lookahead`` samples' blocks."""
        maps, s, c, r = self.maps, 2 * self.n_sections, self.n_channels, self.span // self.rows.step
        if not self._n_blocks:
            return []
        products = np.concatenate(self._products) if len(self._products) > 1 \
            else self._products[0]
        starts = np.concatenate(self._starts) if len(self._starts) > 1 else self._starts[0]
        k_all = products.shape[0]
        if b_top is None:
            last = starts[-1] @ maps.last_forward + products[-1, :, 2 * s + r]
            b_top = last[:, None] * self.zi[None, :]
        k_out = k_all if final else k_all - self.lookahead // self.span
        coupled = (starts.reshape(-1, s) @ maps.coupling).reshape(k_all, c, s)
        coupled += products[:, :, s:2 * s]
        entering = np.empty((k_all, c, s))  # backward state entering each block's end
        entering[-1] = b_top
        for i in range(k_all - 1, 0, -1):
            np.matmul(entering[i], maps.backward, out=entering[i - 1])
            entering[i - 1] += coupled[i]
        del coupled
        out = (starts[:k_out].reshape(-1, s) @ maps.out_forward).reshape(k_out, c, r)
        out += (entering[:k_out].reshape(-1, s) @ maps.out_backward).reshape(k_out, c, r)
        out += products[:k_out, :, 2 * s:2 * s + r]
        del entering
        out = out.transpose(0, 2, 1).reshape(-1, c)  # (rows on the grid, channels)
        end = self._blocks_start + k_out * self.span
        pieces = self._pick(out, self._blocks_start, end, self.rows.step)
        # the lookahead's blocks stay for the next pass (copies: the rest is freed)
        self._products, self._starts = [products[k_out:].copy()], [starts[k_out:].copy()]
        self._n_blocks = k_all - k_out
        self._blocks_start = end
        return pieces

    def _finish(self) -> list[tuple[int, np.ndarray]]:
        """The last inputs and the end padding with sosfilt, then the pending blocks."""
        tail = self._tail
        end = 2.0 * tail[:, -1:] - tail[:, -2:-(self.padlen + 2):-1]
        rest = np.concatenate([self._partial, end], axis=1)
        f_rest, _ = self._sosfilt(self.sos, rest, axis=-1,
                                  zi=_sections_state(self._state, self.n_sections))
        b0 = f_rest[:, -1:] * self.zi[None, :]
        y_rest, b_top = self._sosfilt(self.sos, f_rest[:, ::-1], axis=-1,
                                      zi=_sections_state(b0, self.n_sections))
        pieces = self._backward(final=True, b_top=_flat_state(b_top))
        pieces += self._pick(y_rest[:, ::-1].T, self._partial_start, self.n_samples)
        self._done = True
        self._products, self._starts, self._n_blocks = [], [], 0
        return pieces

    def _pick(self, y: np.ndarray, first: int, end: int, every: int = 1
              ) -> list[tuple[int, np.ndarray]]:
        """The rows among the samples ``first, first + every, ..`` (the rows of ``y``,
        (m, n_channels)) below ``end``, as a piece ``(k, values)``; [] when none."""
        rows = self.rows
        lo, hi = max(first, rows.start), min(end, rows.stop, first + every * y.shape[0])
        lo += (-(lo - rows.start)) % rows.step
        if hi <= lo:
            return []
        if every == 1:
            values = y[lo - first: hi - first: rows.step]
        else:  # first on the grid, every == rows.step
            values = y[(lo - first) // every: (hi - first + every - 1) // every]
        return [((lo - rows.start) // rows.step, values)]
