"""A function evaluated through its buffer computes what a call through CasADi's wrapper computes."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from sigint import default_sigint  # noqa: E402

from vfopt.optimize.buffered import BufferedFunction, zeros  # noqa: E402


def _function() -> object:
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 2)
    return ca.Function("f", [x, p], [ca.sin(x) * p[0] + p[1], ca.sumsqr(x) / p[1]])


def test_the_same_doubles_as_a_call_through_the_wrapper() -> None:
    f = _function()
    buffered = BufferedFunction(f)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x, p = rng.normal(size=3), rng.uniform(0.5, 2.0, size=2)
        ours = buffered(x, p)
        theirs = [np.asarray(v, dtype=float).ravel() for v in f(x, p)]
        assert [a.tobytes() for a in ours] == [b.tobytes() for b in theirs]


def test_outputs_are_new_arrays_and_arguments_are_read_not_written() -> None:
    buffered = BufferedFunction(_function())
    x, p = np.array([0.1, 0.2, 0.3]), np.array([1.0, 2.0])
    x.setflags(write=False)  # a read-only argument is fine: it is only read
    first, second = buffered(x, p), buffered(x * 2, p)
    with pytest.raises(RuntimeError, match="keeps no statistics"):
        buffered.stats()
    assert not np.shares_memory(first[0], second[0])
    assert first[0].tobytes() != second[0].tobytes()
    assert x.tolist() == [0.1, 0.2, 0.3]


def test_wrong_arguments_are_refused_with_what_was_expected() -> None:
    buffered = BufferedFunction(_function())
    with pytest.raises(ValueError, match="expected 2 arguments, found 1"):
        buffered(np.zeros(3))
    with pytest.raises(ValueError, match="expected argument 1 of 2 values, found 3"):
        buffered(np.zeros(3), np.zeros(3))


def test_a_solver_through_its_buffer_solves_as_through_the_wrapper() -> None:
    """sqpmethod with qpOASES (whose QPs hot-start from the last one): two fresh solvers, the
    same solves in the same order, one through each path, give the same doubles; multipliers
    left unset in the wrapper's call are zeros in the buffer's."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p")
    objective = (x[0] - p) ** 2 + ca.sin(x[1]) ** 2 + x[1] ** 2 * 0.1
    nlp = {"x": x, "p": p, "f": objective, "g": ca.vertcat(x[0] * x[1], x[0] + x[1])}
    options = {
        "print_time": False, "print_header": False, "print_iteration": False, "print_status": False,
        "qpsol": "qpoases", "qpsol_options": {"printLevel": "none"}, "error_on_fail": False,
    }
    plain = ca.nlpsol("plain", "sqpmethod", nlp, options)
    buffered = BufferedFunction(ca.nlpsol("buffered", "sqpmethod", nlp, options), statistics=True)
    lbx, ubx, lbg, ubg = np.full(2, -3.0), np.full(2, 3.0), np.array([-1.0, -2.0]), np.array([1.0, 2.0])
    first = plain(x0=[0.5, 0.5], p=1.5, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    ours = buffered(np.array([0.5, 0.5]), np.array([1.5]), lbx, ubx, lbg, ubg, zeros(2), zeros(2))
    assert [np.asarray(first[k]).ravel().tobytes() for k in ("x", "f", "lam_x", "lam_g")] == [
        ours[i].tobytes() for i in (0, 1, 3, 4)
    ]
    assert buffered.stats()["iter_count"] == plain.stats()["iter_count"] > 0
    warm = plain(x0=first["x"], p=1.4, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_x0=first["lam_x"], lam_g0=first["lam_g"])
    ours = buffered(ours[0], np.array([1.4]), lbx, ubx, lbg, ubg, ours[3], ours[4])
    assert np.asarray(warm["x"]).ravel().tobytes() == ours[0].tobytes()
    assert buffered.stats()["return_status"] == plain.stats()["return_status"]


def test_statistics_are_per_call_as_the_wrappers_are() -> None:
    """A buffer's counters add up over calls; its statistics are each call's, read once, twice or not at all."""
    x = ca.SX.sym("x", 2)
    p = ca.SX.sym("p")
    nlp = {"x": x, "p": p, "f": (x[0] - p) ** 2 + x[1] ** 4, "g": x[0] + x[1]}
    options = {"print_time": False, "print_header": False, "print_iteration": False, "print_status": False,
               "qpsol": "qpoases", "qpsol_options": {"printLevel": "none"}}
    plain = ca.nlpsol("plain", "sqpmethod", nlp, options)
    buffered = BufferedFunction(ca.nlpsol("buffered", "sqpmethod", nlp, options), statistics=True)
    with pytest.raises(RuntimeError, match="has not been called"):
        buffered.stats()
    counts = []
    for read in (True, False, True, True):
        plain(x0=[3.0, 1.0], p=1.0, lbg=1.0, ubg=2.0)
        buffered(np.array([3.0, 1.0]), np.array([1.0]), np.full(2, -np.inf), np.full(2, np.inf), np.array([1.0]),
                 np.array([2.0]), zeros(2), zeros(1))
        if read:
            ours, theirs = buffered.stats(), plain.stats()
            assert buffered.stats() == ours  # a second read: the same
            counts.append(ours["n_call_nlp_jac_fg"])
            assert ours["n_call_nlp_jac_fg"] == theirs["n_call_nlp_jac_fg"] > 1
            assert ours["iter_count"] == theirs["iter_count"]
            assert 0.0 < ours["t_wall_nlp_jac_fg"] < ours["t_wall_total"]
    assert len(set(counts)) == 1


_CTRL_C = """
import os, signal, threading, time
import casadi as ca
import subprocess
import sys

import numpy as np
from vfopt.optimize.buffered import BufferedFunction, zeros
from vfopt.optimize.interrupt import interrupts_kept

n = 400  # a chained Rosenbrock that IPOPT, asked for tol 1e-300, iterates on until its wall-time limit
x = ca.SX.sym("x", n)
f = ca.sum1((x[1:] - x[:-1] ** 2) ** 2 * 100 + (1 - x[:-1]) ** 2)
options = {"print_time": False, "ipopt": {"print_level": 0, "sb": "yes", "max_iter": 10**6, "tol": 1e-300,
           "acceptable_iter": 0, "max_wall_time": 10.0, "hessian_approximation": "limited-memory"}}
solver = BufferedFunction(ca.nlpsol("s", "ipopt", {"x": x, "f": f}, options), statistics=True)
threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
started = time.perf_counter()
try:
    with interrupts_kept():
        solver(np.full(n, -1.0), np.zeros(0), np.full(n, -np.inf), np.full(n, np.inf), np.zeros(0), np.zeros(0),
               zeros(n), np.zeros(0))
    print("finished", solver.stats()["return_status"])
except KeyboardInterrupt:
    print(f"KeyboardInterrupt after {time.perf_counter() - started:.1f} s")
"""


def test_ctrl_c_during_a_buffered_solve_is_a_keyboard_interrupt() -> None:
    """CasADi's check for Ctrl-C runs Python's handler inside the buffer's evaluation: the caller
    gets the KeyboardInterrupt (not the SystemError CPython wraps it in), as through the wrapper."""
    done = subprocess.run([sys.executable, "-c", _CTRL_C], capture_output=True, text=True, timeout=120,
                          preexec_fn=default_sigint)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("KeyboardInterrupt after "), (done.stdout, done.stderr[-2000:])
    assert float(done.stdout.split()[2]) < 5.0  # stopped by the signal, not by the 10 s limit
