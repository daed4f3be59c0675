"""The identified map from speaker-group drives to the two wave amplitudes, and its inversion.

Drives are complex per group, ``D_p = V_p e^{i phi_p}`` (``V_p`` the Vpp of every channel of group p,
``phi_p`` its phase in the generator's convention). A group is one speaker or a pair in anti-phase.
The model is

    |a+| = |sum_p b+_p k_p(V_p) D_p|,    |a-| = |sum_p b-_p k_p(V_p) D_p|

with ``b+`` and ``b-`` complex responses (Pa per Vpp at the probe level) and ``k(V)`` a real
compression factor (1 at the probe level): a soft limiter whose saturation level is fitted to the
iterations, which handles the speakers' saturation.

Only the magnitudes are ever compared with measurements: the pressure record has no phase reference
to the generator, and the nodal line's drift turns ``arg(a-/a+)`` at tens of rad/s, so each wave's
responses are known up to one common phase per wave. That is all the tuning needs, because the target
(a spin ratio and an amplitude) fixes only |a+| and |a-|. The responses are therefore found by phase
retrieval: with two groups, four probes (each alone, both in phase, both in quadrature) give the
Hermitian products ``b_p conj(b_q)`` linearly, and the responses follow as its leading eigenvector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from foundation.errors import CtcError

MAX_COMPRESSION = 5.0
"""Largest fitted ``probe_vpp / S`` of the soft limiter (S the saturation level; 0 = linear)."""


class ModeResponseError(CtcError):
    """The probes cannot identify the speaker-to-mode response."""


def probe_design(n_groups: int) -> list[np.ndarray]:
    """Unit drives of the ``n^2`` probes: each group alone, then every two in phase and in quadrature."""
    probes = [np.eye(n_groups, dtype=complex)[p] for p in range(n_groups)]
    for p in range(n_groups):
        for q in range(p + 1, n_groups):
            for z in (1.0, 1.0j):
                d = np.zeros(n_groups, dtype=complex)
                d[p], d[q] = 1.0, z
                probes.append(d)
    return probes


def _hermitian_rows(drives: np.ndarray) -> np.ndarray:
    """Rows mapping the real parameters of a Hermitian H to ``D^T H conj(D)`` for each drive D."""
    n = drives.shape[1]
    cols = [np.abs(drives[:, p]) ** 2 for p in range(n)]
    for p in range(n):
        for q in range(p + 1, n):
            cross = drives[:, p] * np.conj(drives[:, q])
            cols += [2.0 * cross.real, -2.0 * cross.imag]
    return np.stack(cols, axis=1)


def _retrieve(drives: np.ndarray, amplitudes: np.ndarray) -> np.ndarray:
    """Responses b (up to a common phase) with ``|b . D_i| = amplitude_i``: linear, then refined."""
    n = drives.shape[1]
    params, *_ = np.linalg.lstsq(_hermitian_rows(drives), amplitudes**2, rcond=None)
    h = np.diag(params[:n]).astype(complex)
    k = n
    for p in range(n):
        for q in range(p + 1, n):
            h[p, q] = params[k] + 1j * params[k + 1]
            h[q, p] = np.conj(h[p, q])
            k += 2
    values, vectors = np.linalg.eigh(h)
    b = np.sqrt(max(values[-1], 0.0)) * vectors[:, -1]
    b = b * np.exp(-1j * np.angle(b[0]))

    def residual(x: np.ndarray) -> np.ndarray:
        bb = np.concatenate([[x[0]], x[1:n] + 1j * x[n:]])
        return np.abs(drives @ bb) - amplitudes

    start = np.concatenate([[b[0].real], b[1:].real, b[1:].imag])
    from scipy.optimize import least_squares  # loaded on first use: the command line starts fast

    x = least_squares(residual, start, method="lm" if drives.shape[0] >= 2 * n - 1 else "trf").x
    return np.concatenate([[x[0]], x[1:n] + 1j * x[n:]])


@dataclass(frozen=True)
class DriveSolution:
    """Group drives for a target, with what the model expects of them."""

    drives: np.ndarray
    """Complex drive per group, Vpp and phase (radians as the argument)."""
    reachable: bool
    """False when the target needs more than the limit on some channel (the drives are then scaled down)."""
    predicted_pa: tuple[float, float]
    needed_vpp: float
    """Largest channel amplitude the target would need (above the limit when unreachable)."""


def _tanh_ratio(x: np.ndarray) -> np.ndarray:
    """``tanh(x) / x`` with its limit 1 at 0."""
    x = np.asarray(x, dtype=float)
    safe = np.where(np.abs(x) < 1e-8, 1.0, x)
    return np.where(np.abs(x) < 1e-8, 1.0, np.tanh(safe) / safe)


class ModeResponse:
    """Identified ``(b+, b-)`` with a soft-limiter compression of the drives, refitted to every record.

    Compression: each channel delivers ``S tanh(V / S)`` for ``V`` Vpp (``S`` the saturation level),
    written relative to the probe level as ``k(V) = [tanh(u V/Vp) / (u V/Vp)] / [tanh(u) / u]`` with
    ``u = Vp / S`` (0 = linear). The probes (all at ``Vp``) fix ``b+`` and ``b-``; the iterations at
    other levels fix ``u``; every new measurement refits all of them together.
    """

    def __init__(self, b_plus: np.ndarray, b_minus: np.ndarray, probe_vpp: float) -> None:
        self.b_plus = np.asarray(b_plus, dtype=complex)
        self.b_minus = np.asarray(b_minus, dtype=complex)
        self.probe_vpp = float(probe_vpp)
        self.compression = 0.0
        """``u = probe_vpp / S``."""
        self.records: list[tuple[np.ndarray, float, float]] = []

    @property
    def n_groups(self) -> int:
        return self.b_plus.size

    @property
    def saturation_vpp(self) -> float:
        """Fitted saturation level ``S`` (inf when no compression is seen)."""
        return self.probe_vpp / self.compression if self.compression > 0 else float("inf")

    @classmethod
    def identify(
        cls, drives: list[np.ndarray], a_plus_pa: list[float], a_minus_pa: list[float], probe_vpp: float
    ) -> ModeResponse:
        """Fit the responses to probe drives (each channel of a driven group at ``probe_vpp``)."""
        d = np.asarray(drives, dtype=complex)
        n = d.shape[1]
        if d.shape[0] < n * n:
            raise ModeResponseError(f"{d.shape[0]} probes cannot identify {n} drive groups (need {n * n})")
        plus, minus = np.asarray(a_plus_pa, dtype=float), np.asarray(a_minus_pa, dtype=float)
        model = cls(_retrieve(d, plus), _retrieve(d, minus), probe_vpp)
        s = np.linalg.svd(np.vstack([model.b_plus, model.b_minus]), compute_uv=False)
        if s[-1] < 1e-3 * s[0]:
            raise ModeResponseError(
                "the speaker groups excite the ACW and CW waves in the same proportion: the spin ratio "
                "cannot be controlled (check the speaker wiring and the pairs configuration)"
            )
        model.records = [(row, float(p), float(m)) for row, p, m in zip(d, plus, minus, strict=True)]
        return model

    def gain(self, vpp: np.ndarray, compression: float | None = None) -> np.ndarray:
        """Compression factor ``k(V)`` (1 at the probe level)."""
        u = self.compression if compression is None else compression
        return _tanh_ratio(u * np.asarray(vpp, dtype=float) / self.probe_vpp) / _tanh_ratio(u)

    def predict(self, drives: np.ndarray) -> tuple[float, float]:
        """Model ``(|a+|, |a-|)`` for group drives."""
        d = np.asarray(drives, dtype=complex)
        e = self.gain(np.abs(d)) * d
        return float(abs(self.b_plus @ e)), float(abs(self.b_minus @ e))

    def _pack(self) -> np.ndarray:
        parts = []
        for b in (self.b_plus, self.b_minus):
            b = b * np.exp(-1j * np.angle(b[0]))
            parts += [[b[0].real], b[1:].real, b[1:].imag]
        return np.concatenate([*parts, [self.compression]])

    def _unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        n = self.n_groups
        m = 2 * n - 1
        waves = [np.concatenate([[y[0]], y[1:n] + 1j * y[n:m]]) for y in (x[:m], x[m : 2 * m])]
        return waves[0], waves[1], float(x[-1])

    def correct(self, drives: np.ndarray, a_plus_pa: float, a_minus_pa: float) -> None:
        """Add a measurement and refit responses and compression to every record so far."""
        self.records.append((np.asarray(drives, dtype=complex), float(a_plus_pa), float(a_minus_pa)))
        d = np.array([r[0] for r in self.records])
        measured = np.array([[r[1], r[2]] for r in self.records])
        scale = max(float(measured.max()), 1e-9)

        def residual(x: np.ndarray) -> np.ndarray:
            b_plus, b_minus, u = self._unpack(x)
            e = self.gain(np.abs(d), u) * d
            return (np.stack([np.abs(e @ b_plus), np.abs(e @ b_minus)], axis=1) - measured).ravel() / scale

        x0 = self._pack()
        lower = np.full(x0.size, -np.inf)
        upper = np.full(x0.size, np.inf)
        lower[-1], upper[-1] = 0.0, MAX_COMPRESSION
        x0[-1] = np.clip(x0[-1], 0.0, MAX_COMPRESSION)
        from scipy.optimize import least_squares  # loaded on first use: the command line starts fast

        x = least_squares(residual, x0, bounds=(lower, upper), method="trf").x
        self.b_plus, self.b_minus, self.compression = self._unpack(x)

    def solve(
        self,
        target_plus_pa: float,
        target_minus_pa: float,
        max_vpp: float,
        channels_per_group: list[int],
        n_beta: int = 720,
    ) -> DriveSolution:
        """Drives giving the target, least total drive among those within ``max_vpp``.

        The targets fix |a+| and |a-| only: every relative phase ``beta`` between the waves is a
        solution ``E(beta) = pinv([b+; b-]) (T+, T- e^{i beta})`` of effective drives; the compression
        model turns each into channel amplitudes (infinite beyond saturation). When no ``beta`` stays
        within the limit, the one with the smallest largest amplitude is scaled down to the limit (the
        model then keeps the spin ratio).
        """
        pinv = np.linalg.pinv(np.vstack([self.b_plus, self.b_minus]))
        beta = np.linspace(0.0, 2.0 * np.pi, n_beta, endpoint=False)
        targets = np.stack(
            [np.full(n_beta, target_plus_pa, dtype=complex), target_minus_pa * np.exp(1j * beta)]
        )
        effective = (pinv @ targets).T  # (n_beta, groups)
        vpp = self.vpp_for(np.abs(effective))
        peak = vpp.max(axis=1)
        feasible = peak <= max_vpp
        if feasible.any():
            total = np.where(feasible, vpp @ np.asarray(channels_per_group, dtype=float), np.inf)
            i = int(np.argmin(total))
            reachable, scale = True, 1.0
        else:
            i = int(np.argmin(peak))
            reachable, scale = False, self._scale_to_limit(np.abs(effective[i]), max_vpp)
        e = effective[i] * scale
        drives = self.vpp_for(np.abs(e)) * np.exp(1j * np.angle(e))
        return DriveSolution(drives, reachable, self.predict(drives), float(peak[i]))

    def vpp_for(self, effective_vpp: np.ndarray) -> np.ndarray:
        """Channel Vpp whose compressed drive is ``effective_vpp`` (inf beyond saturation)."""
        e = np.asarray(effective_vpp, dtype=float)
        u = self.compression
        if u <= 0:
            return e.copy()
        arg = e * u * _tanh_ratio(u) / self.probe_vpp
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(arg < 1.0, self.probe_vpp / u * np.arctanh(np.minimum(arg, 1.0 - 1e-16)), np.inf)

    def _scale_to_limit(self, effective: np.ndarray, max_vpp: float) -> float:
        """Largest scale of the effective drives keeping every channel within ``max_vpp`` (bisection)."""
        low, high = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (low + high)
            if self.vpp_for(effective * mid).max() <= max_vpp:
                low = mid
            else:
                high = mid
        return low

    def to_dict(self) -> dict[str, object]:
        """The identified model as plain numbers (for the run file)."""
        return {
            "probe_vpp": self.probe_vpp,
            "saturation_vpp": None if np.isinf(self.saturation_vpp) else self.saturation_vpp,
            "b_plus_abs_pa_per_vpp": np.abs(self.b_plus).tolist(),
            "b_plus_phase_deg": np.rad2deg(np.angle(self.b_plus)).tolist(),
            "b_minus_abs_pa_per_vpp": np.abs(self.b_minus).tolist(),
            "b_minus_phase_deg": np.rad2deg(np.angle(self.b_minus)).tolist(),
            "records": len(self.records),
        }
