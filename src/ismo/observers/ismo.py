"""The integral sliding mode observer (ISMO) of Zhang, Leibold and Wollherr.

Equations refer to the paper "Integral Sliding Mode Observer Based Disturbance Estimation
for Euler-Lagrangian Systems" (shared/paper). See docs/theory.md for the discretisation.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Final, Literal

import numpy as np

from ismo._validation import positive_scalar, whole_number
from ismo.errors import InvalidParameterError, MissingDependencyError, ObserverDivergedError
from ismo.observers import _kernels
from ismo.observers.base import Fault, FaultSettings, FloatArray, Observer
from ismo.observers.filters import FirstOrderLowPass, SecondOrderLowPass
from ismo.observers.gains import ISMOGains

if TYPE_CHECKING:
    from ismo.model.robot import Robot

__all__ = ["IntegralSlidingModeObserver", "shrink_factor"]

#: Default extraction filter and its τ [s]; see docs/theory.md, "Extraction filter".
DEFAULT_EXTRACTION_FILTER: Final = "butterworth"
DEFAULT_FILTER_TIME_CONSTANT = 2.5e-3
_P_FAULTS = _kernels.PARAMS.index("faults_out")
_P_HISTORY = _kernels.PARAMS.index("history")
#: Largest dt·(Γ2 + ε_s/δ_u) run without substeps; explicit first-order loops need < 2.
_MAX_EXPLICIT_LOOP_GAIN = 2.0
#: Most internal substeps per sample; more means the gains do not suit dt.
_MAX_SUBSTEPS = 1000


def shrink_factor(p: float, g: float, delta: float) -> float:
    """Solve the backward-Euler step of a boundary-layer unit-vector term in closed form.

    The implicit update x = w − g·x/(‖x‖ + δ) has a solution parallel to w, x = f·w,
    whose norm r = f·‖w‖ is the positive root of r² + (δ + g − p) r − p δ = 0 with
    p = ‖w‖. For δ = 0 it is r = max(p − g, 0), the exact sign-function step.

    Args:
        p: ‖w‖, norm of the explicit prediction.
        g: step times gain, dt·k [same unit as p].
        delta: boundary layer δ [same unit as p].

    Returns:
        The factor f = r/p in [0, 1] (1 when p = 0).
    """
    if p <= 0.0:
        return 1.0
    bq = delta + g - p
    if bq > 0.0:
        # Stable form of the positive root when b > 0 (no cancellation).
        r = 2.0 * p * delta / (bq + math.sqrt(bq * bq + 4.0 * p * delta))
    else:
        r = 0.5 * (-bq + math.sqrt(bq * bq + 4.0 * p * delta))
    return r / p


def _extraction_filter(
    kind: str, time_constant: float, h: float, n: int
) -> FirstOrderLowPass | SecondOrderLowPass:
    """Build the extraction filter for a (sub)step h; see ``extraction_filter``."""
    if kind == "first_order":
        return FirstOrderLowPass(time_constant, h, n)
    if kind == "butterworth":
        return SecondOrderLowPass(1.0 / time_constant, h, n, damping_ratio=math.sqrt(0.5))
    if kind == "critically_damped":
        return SecondOrderLowPass(1.0 / time_constant, h, n, damping_ratio=1.0)
    raise InvalidParameterError(
        "extraction_filter must be 'first_order', 'butterworth' or 'critically_damped', "
        f"but got {kind!r}."
    )


class IntegralSlidingModeObserver(Observer):
    r"""Integral sliding mode observer of joint velocity and external joint torque.

    The observer (16) with the boundary-layer inputs (50):

    .. math::

        \dot{\hat x}_1 &= \hat x_2 - \Gamma_1 e_1 + u_1, \qquad e_1 = \hat x_1 - x_1 \\
        \dot{\hat x}_2 &= \hat M^{-1}(x_1)\,(\tau - \hat C(x_1,\hat x_2)\hat x_2
                          - \hat G(x_1) - \hat F(\hat x_2)) + \Gamma_2 u_1 + u_2 \\
        u_1 &= -\frac{\alpha_s e_1}{\|e_1\|+\delta_e}
               - (\varrho_s + \|\hat x_2\|)\frac{s}{\|s\|+\delta_s} \\
        u_2 &= \frac{\epsilon_s u_1}{\|u_1\| + \delta_u} \\
        s &= e_1 + \int_0^t \Big(\frac{\alpha_s e_1}{\|e_1\|+\delta_e}
             + \Gamma_1 e_1\Big)\,d\tau - e_1(0)          \quad (18), (50)

    The switching function obeys ṡ = e2 − (ϱ_s + ‖x̂2‖) s/(‖s‖ + δ_s) with
    e2 = x̂2 − x2, from (29).

    Disturbance extraction. From (20), when e1 and e2 rest near zero the whole injection
    Γ2 u1 + u2 balances d + h, so the estimate is the filtered injection (24):

    .. math::

        \hat d = F(s)\,[\Gamma_2 u_1 + u_2], \qquad \hat d_{ext} = \hat M(q)\,\hat d.

    The paper takes u2 alone (23); with boundary layers Γ2 u1 carries a large share of
    the disturbance, so u2 alone underestimates it (docs/theory.md). The paper's F is the
    first-order (25), 1/(τ s + 1); the default here is the second-order Butterworth
    ω²/(s² + √2 ω s + ω²), ω = 1/τ, τ = 2.5 ms: the injection carries encoder
    quantisation differentiated twice, and at equal delay the second-order filter passes
    several times less of it (docs/theory.md, "Extraction filter").

    Discretisation (``discretization``):
        * ``"implicit"`` (default): the two unit-vector terms of u1 are integrated by
          backward Euler, each in closed form (:func:`shrink_factor`); the dynamics term
          and the u2 injection are explicit. This removes the sample-rate chattering of
          explicit Euler, whose s-loop gain dt·(ϱ_s+‖x̂2‖)/δ_s is 2.4 with Table V at
          1 kHz. When dt·(Γ2 + ε_s/δ_u) exceeds 2, the stability limit of an
          explicit first-order loop, the interval is split into internal substeps
          with linearly interpolated positions.
        * ``"euler"``: forward Euler on (16), as in the paper.

    Args:
        robot: the observer's model (M̂, Ĉ, Ĝ, F̂ come from it).
        gains: observer gains, e.g. ``ISMOGains.paper()`` (Table V).
        dt: sample period [s].
        filter_time_constant: τ of the extraction filter [s]; default 2.5 ms.
        discretization: ``"implicit"`` or ``"euler"``.
        substeps: internal substeps per sample for ``"implicit"``; ``None`` chooses
            the smallest number with dt/substeps·(Γ2 + ε_s/δ_u) ≤ 2.
        extraction: ``"injection"`` (default) filters the whole injection Γ2 u1 + u2;
            ``"u2"`` filters u2 alone, as (23) reads (kept to show the bias).
        extraction_filter: the low-pass that extracts the equivalent injection:
            ``"first_order"`` is (25), 1/(τ s + 1), delay τ; ``"butterworth"`` is
            ω²/(s² + √2 ω s + ω²) with ω = 1/τ, delay ≈ √2 τ; ``"critically_damped"``
            is 1/(τ s + 1)², delay ≈ 2τ. At equal delay the second-order filters pass
            less of the injection's high-frequency (quantisation) content
            (docs/theory.md, "Extraction filter").
        divergence_threshold: a velocity estimate with a larger norm [rad/s] raises
            :class:`~ismo.ObserverDivergedError`.
        backend: inner loop of the implicit scheme: ``"numba"`` (compiled, extra
            ``ismo[fast]``), ``"numpy"``, or ``"auto"`` (numba when installed). Both give
            the same numbers to round-off.
        faults: fault handling (gaps, spikes, saturation); default ``FaultSettings()``.
    """

    name = "ismo"

    def __init__(
        self,
        robot: Robot,
        gains: ISMOGains,
        dt: float,
        *,
        filter_time_constant: float = DEFAULT_FILTER_TIME_CONSTANT,
        discretization: Literal["implicit", "euler"] = "implicit",
        substeps: int | None = None,
        extraction: Literal["injection", "u2"] = "injection",
        extraction_filter: Literal[
            "first_order", "butterworth", "critically_damped"
        ] = DEFAULT_EXTRACTION_FILTER,
        divergence_threshold: float = 1e4,
        backend: Literal["auto", "numpy", "numba"] = "auto",
        faults: FaultSettings | None = None,
    ) -> None:
        """Build the observer; see the class docstring for the arguments."""
        super().__init__(robot, dt, faults=faults)
        if not isinstance(gains, ISMOGains):
            raise InvalidParameterError(
                f"gains must be an ismo.ISMOGains, but got {type(gains).__name__}; "
                "use ISMOGains.paper() or ismo.design_gains(...)."
            )
        if discretization not in ("implicit", "euler"):
            raise InvalidParameterError(
                f"discretization must be 'implicit' or 'euler', but got {discretization!r}."
            )
        if extraction not in ("injection", "u2"):
            raise InvalidParameterError(
                f"extraction must be 'injection' or 'u2', but got {extraction!r}."
            )
        self.gains = gains
        self.discretization = discretization
        self.extraction = extraction
        self._u2_only = extraction == "u2"
        self.filter_time_constant = positive_scalar("filter_time_constant", filter_time_constant)
        self.divergence_threshold = positive_scalar("divergence_threshold", divergence_threshold)
        n = self.nv
        self._g1 = gains.gamma1_vector(n)
        self._g2 = gains.gamma2_vector(n)
        loop_gain = float(self._g2.max()) + (
            gains.eps_s / gains.delta_u if gains.delta_u > 0 else math.inf
        )
        if substeps is None:
            need = (
                self.dt * loop_gain / _MAX_EXPLICIT_LOOP_GAIN if math.isfinite(loop_gain) else 1.0
            )
            if not need <= _MAX_SUBSTEPS:
                raise InvalidParameterError(
                    f"The e2 loop gain Γ2 + ε_s/δ_u = {loop_gain:.6g} 1/s is too stiff for "
                    f"dt = {self.dt!r} s: it would need {need:.3g} internal substeps per sample "
                    f"(at most {_MAX_SUBSTEPS}). Design gains for this dt with "
                    "ismo.design_gains(robot, dt=...), or pass substeps= explicitly."
                )
            m = max(1, math.ceil(need))
        else:
            m = whole_number("substeps", substeps, maximum=_MAX_SUBSTEPS)
        self.substeps = m
        h = self.dt / m
        self._h = h
        self._phi, self._gam = _extraction_filter(
            extraction_filter, self.filter_time_constant, h, n
        ).transition
        self.extraction_filter = extraction_filter
        self._first_order = extraction_filter == "first_order"
        self._c1 = 1.0 - h * self._g1  # e1 decay by Γ1 over one (sub)step
        # State (allocated once; reset() fills it). The implicit scheme's vectors are rows
        # of one array, so the compiled kernel takes them in a single argument.
        packed = np.zeros((len(_kernels.ROWS), n))
        self._packed = packed
        row = {name: packed[i] for i, name in enumerate(_kernels.ROWS)}
        self._x2 = row["x2"]
        self._s_prev = row["s"]
        self._e1 = row["e1"]
        self._hacc = row["hacc"]
        self._dh = row["dh"]
        self._dh2 = row["dh2"]
        self._q_prev = row["q_prev"]
        row["c1"][:] = self._c1
        self._c1 = row["c1"]
        row["g2"][:] = self._g2
        self._buf_sm = row["sm"]
        self._buf_w = row["w"]
        self._buf_u1 = row["u1"]
        self._params = _kernels.pack_params(
            {
                "h": h,
                "rho_s": gains.rho_s,
                "alpha_s": gains.alpha_s,
                "eps_s": gains.eps_s,
                "delta_e": gains.delta_e,
                "delta_s": gains.delta_s,
                "delta_u": gains.delta_u,
                "substeps": m,
                "glitch_threshold": self._glitch,
                "check_saturation": 1.0 if self._check_saturation else 0.0,
                "faults_out": 0.0,
                "history": 0.0,
                "phi00": self._phi[0, 0],
                "phi01": self._phi[0, 1],
                "phi10": self._phi[1, 0],
                "phi11": self._phi[1, 1],
                "gam0": self._gam[0],
                "gam1": self._gam[1],
            }
        )
        row["inv_effort"][:] = self._inv_effort
        constant = {"c1", "g2", "inv_effort"}
        self._state_rows = [i for i, r in enumerate(_kernels.ROWS) if r not in constant]
        self._q_used = row["q_used"]
        self._q_prev2 = row["q_prev2"]
        if backend not in ("auto", "numpy", "numba"):
            raise InvalidParameterError(
                f"backend must be 'auto', 'numpy' or 'numba', but got {backend!r}."
            )
        if backend == "numba" and not _kernels.HAVE_NUMBA:
            raise MissingDependencyError(
                "backend='numba' needs numba; install it with: pip install 'ismo[fast]'."
            )
        use_kernel = discretization == "implicit" and backend != "numpy" and _kernels.HAVE_NUMBA
        self._kernel = _kernels.implicit_kernel if use_kernel else None
        # The compiled kernel screens for spikes and saturation itself (same rules).
        self._screens_inside = use_kernel
        #: The backend that runs the inner loop: "numba" or "numpy".
        self.backend = "numba" if use_kernel else "numpy"
        self._acc = np.zeros(n)
        self._b = np.zeros(n)
        self._y = np.zeros(n)
        self._u1 = np.zeros(n)
        self._g2_scalar = float(self._g2[0]) if np.all(self._g2 == self._g2[0]) else None
        self._x1_0 = np.zeros(n)

    # -- state ---------------------------------------------------------------------------
    def _reset(
        self, q0: FloatArray, *, q0_hat: Any = None, v0_hat: Any = None, **extra: Any
    ) -> None:
        """Set x̂1(0) = ``q0_hat`` (default q0) and x̂2(0) = ``v0_hat`` (default 0)."""
        x1, v0 = self._initial_state(q0, q0_hat, v0_hat, extra)
        self._x1_0[:] = x1
        # Clear every state row (also after a divergence), keep the constant ones.
        for i in self._state_rows:
            self._packed[i] = 0.0
        self._x2[:] = v0
        self._params[_P_FAULTS] = 0.0
        self._params[_P_HISTORY] = 0.0
        self._acc[:] = 0.0
        self._b[:] = 0.0
        self._y[:] = 0.0
        self._u1[:] = 0.0

    @property
    def position_error(self) -> FloatArray:
        """e1 = x̂1 − x1 at the last sample [rad] (a copy)."""
        return self._e1.copy()

    @property
    def position_estimate(self) -> FloatArray:
        """x̂1 at the last sample [rad] (a copy)."""
        return self._q_prev + self._e1

    # -- one sample ----------------------------------------------------------------------
    def _step(
        self,
        k: int,
        q: FloatArray,
        tau: FloatArray,
        v: FloatArray | None,
        out_velocity: FloatArray,
        out_tau_ext: FloatArray,
        out_sliding: FloatArray,
    ) -> int:
        x2 = self._x2
        faults = 0
        if self._kernel is not None and k > 0:
            nx2 = self._kernel(self._packed, self._params, q, tau, self._u2_only)
            faults = int(self._params[_P_FAULTS])
            if faults < 0:
                self._check_finite(self._index, q=q, tau=tau)
            q = self._q_used
        else:
            if k == 0:
                # s(0) = 0 by construction of (18): no reaching phase.
                np.subtract(self._x1_0, q, out=self._e1)
                self._s_prev[:] = 0.0
                if self.discretization == "euler":
                    self._euler_inputs(q)
                if self._kernel is not None:
                    self._check_finite(self._index, q=q, tau=tau)
                    self._q_prev2[:] = q
                    self._params[_P_HISTORY] = 1.0
                    if self._check_saturation and np.any(np.abs(tau) * self._inv_effort >= 1.0):
                        faults = int(Fault.SATURATION)
            elif self.discretization == "implicit":
                m = self.substeps
                dq = q - self._q_prev
                if m > 1:
                    dq /= m
                for _ in range(m):
                    self._implicit_substep(dq)
            else:
                self._euler_step(q)
            self._q_prev[:] = q
            nx2 = math.sqrt(float(x2 @ x2))
        if not nx2 < self.divergence_threshold:
            raise ObserverDivergedError(
                f"ISMO diverged at sample {self._index}: ‖x̂2‖ = {nx2!r} rad/s exceeds "
                f"divergence_threshold = {self.divergence_threshold} rad/s. Check that the "
                "gains suit dt (ismo.design_gains) and that q is in radians.",
                step=self._index,
            )
        out_velocity[:] = x2
        out_sliding[:] = self._s_prev
        # d̂_ext = M̂(q) d̂ (24): RNEA at zero velocity and gravity.
        out_tau_ext[:] = self._dyn.mass_times(q, self._dh)
        # Model acceleration for the next interval, with τ_k held until t_{k+1}.
        acc = self._dyn.forward_dynamics(q, x2, tau)
        if self.discretization == "implicit":
            np.multiply(acc, self._h, out=self._hacc)
        else:
            self._acc[:] = acc
        return faults

    def _implicit_substep(self, dq: FloatArray) -> None:
        """Advance one (sub)step of length h with backward-Euler unit-vector terms.

        Works in place on preallocated buffers: this is the 1 kHz inner loop.
        """
        g = self.gains
        h = self._h
        x2 = self._x2
        s = self._s_prev
        e1 = self._e1
        sm = self._buf_sm
        w = self._buf_w
        u1 = self._buf_u1
        # Explicit prediction of s from ṡ = e2 + u1 + α e1/(‖e1‖+δe): the Γ1 terms
        # cancel, leaving s⁻ = s_{k-1} + h x̂2 − Δq.
        np.multiply(x2, h, out=sm)
        sm += s
        sm -= dq
        x2 += self._hacc
        ks = g.rho_s + math.sqrt(float(x2 @ x2))
        f = shrink_factor(math.sqrt(float(sm @ sm)), h * ks, g.delta_s)
        # e1 prediction c1·e1 + (s − s_prev), with s = f·s⁻ from the implicit s step.
        np.multiply(self._c1, e1, out=w)
        w -= s
        np.multiply(sm, f, out=s)
        w += s
        fe = shrink_factor(math.sqrt(float(w @ w)), h * g.alpha_s, g.delta_e)
        # u1 = a + b with a = (e1 − w)/h and b = (s − s⁻)/h.
        np.multiply(w, (fe - 1.0) / h, out=u1)
        sm *= (f - 1.0) / h
        u1 += sm
        np.multiply(w, fe, out=e1)
        nu1 = math.sqrt(float(u1 @ u1))
        # Whole injection y = Γ2 u1 + u2, with u2 = ε_s u1/(‖u1‖+δ_u).
        den = nu1 + g.delta_u
        u2g = g.eps_s / den if den > 0.0 else 0.0
        y = w  # reuse: w is no longer needed
        if self._g2_scalar is not None:
            np.multiply(u1, self._g2_scalar + u2g, out=y)
        else:
            np.add(self._g2, u2g, out=y)
            y *= u1
        np.multiply(y, h, out=sm)
        x2 += sm
        if self._u2_only:
            np.multiply(u1, u2g, out=y)
        self._filter(y)

    def _filter(self, ext: FloatArray) -> None:
        """Extraction filter x ← Φx + Γ·ext on (d̂, its second state); overwrites ``ext``."""
        dh, dh2, phi, gam = self._dh, self._dh2, self._phi, self._gam
        if self._first_order:
            dh *= phi[0, 0]
            ext *= gam[0]
            dh += ext
            return
        z1 = dh.copy()
        dh *= phi[0, 0]
        dh += phi[0, 1] * dh2
        dh += gam[0] * ext
        dh2 *= phi[1, 1]
        dh2 += phi[1, 0] * z1
        ext *= gam[1]
        dh2 += ext

    def _euler_inputs(self, q: FloatArray) -> None:
        """Evaluate u1 and the injection at the current state (explicit scheme)."""
        g = self.gains
        e1 = self._e1
        s = self._s_prev
        x2 = self._x2
        ne1 = math.sqrt(float(e1 @ e1))
        ns = math.sqrt(float(s @ s))
        a = (-g.alpha_s / (ne1 + g.delta_e)) * e1 if ne1 > 0 else np.zeros(self.nv)
        ks = g.rho_s + math.sqrt(float(x2 @ x2))
        b = (-ks / (ns + g.delta_s)) * s if ns > 0 else np.zeros(self.nv)
        u1 = a + b
        nu1 = math.sqrt(float(u1 @ u1))
        u2g = g.eps_s / (nu1 + g.delta_u) if nu1 > 0.0 else 0.0
        self._b[:] = b
        self._u1 = u1
        self._y[:] = (self._g2 + u2g) * u1
        self._filter(u2g * u1 if self._u2_only else self._y.copy())

    def _euler_step(self, q: FloatArray) -> None:
        """Forward Euler on (16) over one sample, then evaluate the inputs at t_k."""
        dt = self.dt
        dq = q - self._q_prev
        # ṡ = e2 − k_s s/(‖s‖+δs), ė1 = x̂2 − ẋ1 − Γ1 e1 + u1, both at t_{k-1}.
        self._s_prev += dt * self._x2 + dt * self._b - dq
        self._e1 += dt * (self._x2 - self._g1 * self._e1 + self._u1) - dq
        self._x2 += dt * (self._acc + self._y)
        self._euler_inputs(q)
