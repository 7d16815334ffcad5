"""The closed loop's command from two DMP references, written once (Cython's pure-Python mode: compiled
where it was built, else run as Python; :class:`wbc_dmp.sim.runner.ClosedLoop` obtains it with
``wbc_dmp._compiled.select``).

Each tick the DMP hands over this tick's reference ``ref`` and the next one ``nxt`` (``[x; ẋ; ẍ]``, 9
values each); the controller gets ``cmd = [x; ẋ; a_ff]`` with the tick-mean acceleration
``a_ff = (ẋ_next − ẋ) / dt`` (``tick_ff``) or the DMP's sampled ``ẍ``. A next reference that is not
finite (or whose squared norm overflows) never reaches the controller: it is replaced by the last valid
position at rest, ``[safe; 0; 0]`` (a safe command: the PID brakes the tool onto it).
"""

from __future__ import annotations

import cython  # type: ignore[import-untyped]
from cython.cimports.libc.math import isfinite  # type: ignore[import-untyped]

__all__ = ["LoopCommand"]


@cython.cclass
class LoopCommand:
    """The command's step, with the buffers of the arrays it was last handed: the loop's two reference
    blocks (which alternate between ``ref`` and ``nxt``), its command and safe-position buffers and the
    orientation pair are each converted once."""

    _blk0: cython.double[:, :]
    _blk1: cython.double[:, :]
    _blk0_obj: object
    _blk1_obj: object
    _cmd: cython.double[:]
    _cmd_obj: object
    _safe: cython.double[:]
    _safe_obj: object
    _oc: cython.double[:]
    _oc_obj: object
    _on0: cython.double[:]
    _on1: cython.double[:]
    _on0_obj: object
    _on1_obj: object

    def __init__(self) -> None:
        self._blk0 = self._blk1 = self._cmd = self._safe = self._oc = self._on0 = self._on1 = None
        self._blk0_obj = self._blk1_obj = self._cmd_obj = self._safe_obj = None
        self._oc_obj = self._on0_obj = self._on1_obj = None

    @cython.cfunc
    def _block(self, obj) -> cython.double[:, :]:
        if obj is self._blk0_obj:
            return self._blk0
        if obj is self._blk1_obj:
            return self._blk1
        view: cython.double[:, :] = obj
        self._blk1, self._blk1_obj = self._blk0, self._blk0_obj
        self._blk0, self._blk0_obj = view, obj
        return view

    @cython.cfunc
    def _ori_next(self, obj) -> cython.double[:]:
        if obj is self._on0_obj:
            return self._on0
        if obj is self._on1_obj:
            return self._on1
        view: cython.double[:] = obj
        self._on1, self._on1_obj = self._on0, self._on0_obj
        self._on0, self._on0_obj = view, obj
        return view

    @cython.ccall
    def step(
        self, ref, nxt, inv_dt: cython.double, cmd, safe, tick_ff: cython.bint, ori_cmd=None, ori_nxt=None
    ) -> cython.bint:
        """The command ``cmd`` (9,) for this tick from the blocks ``ref`` and ``nxt`` (float64, (3, 3), rows
        ``x; ẋ; ẍ``): returns whether ``nxt`` was finite (then ``safe`` (3,) = its position), else ``nxt``
        is set to ``[safe; 0; 0]``. With the orientation pair (``ori_cmd``: this tick's ``[q; ω; ω̇]`` (10,),
        ``ori_nxt`` the next one) and ``tick_ff``, also ``ori_cmd``'s ``ω̇ = (ω_next − ω) inv_dt``."""
        r: cython.double[:, :] = self._block(ref)
        n: cython.double[:, :] = self._block(nxt)
        if cmd is not self._cmd_obj:
            self._cmd, self._cmd_obj = cmd, cmd
        if safe is not self._safe_obj:
            self._safe, self._safe_obj = safe, safe
        c: cython.double[:] = self._cmd
        s: cython.double[:] = self._safe
        if r.shape[0] != 3 or r.shape[1] != 3 or n.shape[0] != 3 or n.shape[1] != 3 or c.shape[0] != 9:
            raise ValueError("ref and nxt must have shape (3, 3) and cmd (9,)")
        if s.shape[0] != 3:
            raise ValueError(f"safe must have shape (3,), got ({s.shape[0]},)")
        total: cython.double = 0.0
        i: cython.Py_ssize_t
        j: cython.Py_ssize_t
        x: cython.double
        for i in range(3):
            for j in range(3):
                x = float(n[i, j])  # (as Python: a float, whose square overflows to inf without a warning)
                total += x * x
        finite: cython.bint = isfinite(total)
        for j in range(3):
            if finite:
                s[j] = n[0, j]
            else:
                n[0, j] = s[j]
                n[1, j] = 0.0
                n[2, j] = 0.0
        for j in range(3):
            c[j] = r[0, j]
            c[3 + j] = r[1, j]
            c[6 + j] = (n[1, j] - r[1, j]) * inv_dt if tick_ff else r[2, j]
        if ori_cmd is not None and tick_ff:
            if ori_cmd is not self._oc_obj:
                self._oc, self._oc_obj = ori_cmd, ori_cmd
            oc: cython.double[:] = self._oc
            on: cython.double[:] = self._ori_next(ori_nxt)
            if oc.shape[0] != 10 or on.shape[0] != 10:
                raise ValueError("ori_cmd and ori_nxt must have shape (10,) ([q; w; wd])")
            for j in range(3):
                oc[7 + j] = (on[4 + j] - oc[4 + j]) * inv_dt
        return finite
