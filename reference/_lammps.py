"""Every call into LAMMPS, in a process of its own.

LAMMPS keeps the tangential contact history of granular pairs in an internal
fix; after a ``clear``, or in a second LAMMPS instance in the same process, a
``read_restart`` silently loses it (resting discs then carry forces of order
``mg`` instead of ``0.01 mg``).  Each :class:`reference.lammps.LammpsPile`
therefore drives one *worker process* (``python -m reference._lammps``) that
holds one LAMMPS instance for its whole life: a pile built by ``deposit`` and
a pile restored by ``from_checkpoint`` each start a new worker, so every run and
every resume has a process of its own, also inside a Dask worker that runs many
runs one after another.

Workers are forked from a *fork server*: one process per parent process
(``python -m reference._lammps --fork-server``) that has imported numpy and loaded the
LAMMPS library, but never made a LAMMPS instance (so MPI is not initialised
before the fork), and forks a worker for each request.  A fresh interpreter
spent about 0.2 CPU-seconds on those imports before its first command, and a worker
starts for every avalanche; the fork takes milliseconds.  The forked worker makes
its LAMMPS instance itself, as a fresh process would, so the numbers are the same
(tested against workers started as fresh interpreters, :data:`FORK_SERVER` off).
The server ends when the parent does (its socket closes); a worker ends when its
request pipe closes.  The server waits for its workers, so their CPU time is
available to the parent (:func:`worker_cpu_seconds`, for the benchmarks).

Protocol: the parent writes pickled ``(method, keywords)`` requests on the
worker's standard input; the worker answers each with a pickled
``("ok", result)`` or ``("error", kind, message)`` on a private copy of its
standard output (file descriptor 1 itself is pointed at standard error before
LAMMPS is loaded, so nothing LAMMPS prints can corrupt the channel).  The
worker exits when its standard input closes (the parent ended or was killed).

The physics (contact laws, rest criterion, sticky floor) is documented in
:mod:`reference.lammps`; this module only carries it out.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import math
import os
import pickle
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path
from typing import Any

import numpy as np

from engine_api import InputError
from reference.landing import landing_position

__all__ = ["FORK_SERVER", "LammpsUnavailableError", "Worker", "load_lammps", "top_contact_height",
           "worker_cpu_seconds"]

#: Fork workers from the fork server (module text); False starts each one as a
#: fresh interpreter (``python -m reference._lammps``), the slower way kept for tests.
FORK_SERVER = True

#: Atom types: mobile discs, discs frozen on the floor, a disc taken out
#: (excluded from every interaction and from integration until it is re-dropped).
TYPE_MOBILE, TYPE_FROZEN, TYPE_ABSENT = 1, 2, 3


class LammpsUnavailableError(ImportError):
    """The LAMMPS Python module or its MPI library cannot be loaded."""


def load_lammps():
    """The ``lammps`` class, after loading the MPI library it links against.

    The ``lammps[mpi]`` wheel links ``libmpi.so.12`` from the environment's
    ``lib/`` folder, which is not on the loader's path: it is loaded first with
    ``RTLD_GLOBAL`` so that the LAMMPS library finds its symbols.
    """
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix)):
        library = Path(prefix) / "lib" / "libmpi.so.12"
        if library.is_file():
            try:
                ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)
            except OSError as error:
                raise LammpsUnavailableError(f"cannot load {library.name}: {error}") from None
            break
    try:
        from lammps import lammps
    except (ImportError, OSError) as error:
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise LammpsUnavailableError(
            f"cannot load LAMMPS (install the 'lammps[mpi]' package): {message}"
        ) from None
    return lammps


def top_contact_height(x: np.ndarray, y: np.ndarray, x0: float, radius: float,
                       period: float | None, radii: np.ndarray | None = None) -> float:
    """Height of a disc centre falling vertically at ``x0`` at its first contact.

    The highest ``y_j + sqrt(D_j^2 - dx_j^2)`` over the discs with ``|dx_j| < D_j``
    (``dx`` the minimum image when ``period`` is given), or ``R`` (the floor);
    the contact distance ``D_j`` is ``2R`` or, with the discs' ``radii``,
    ``R + r_j`` (``R = radius``, the falling disc's).
    """
    dx = np.asarray(x) - x0
    if period is not None:
        dx -= period * np.round(dx / period)
    if radii is None:
        reach = 2.0 * radius
        near = np.abs(dx) < reach
        if not near.any():
            return radius
        return float(np.max(np.asarray(y)[near] + np.sqrt(reach * reach - dx[near] ** 2)))
    reach = radius + np.asarray(radii)
    near = np.abs(dx) < reach
    if not near.any():
        return radius
    return float(np.max(np.asarray(y)[near] + np.sqrt(reach[near] ** 2 - dx[near] ** 2)))


# -- the parent's side ------------------------------------------------------------------


def _worker_environment() -> dict[str, str]:
    """The environment of a worker (and of the fork server its workers come from)."""
    env = dict(os.environ)
    # The worker must import this package from where the parent found it.
    package_root = str(Path(__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([package_root, *filter(None, [env.get("PYTHONPATH")])])
    # One thread: the machine's cores belong to the runs, not to one run.  The
    # worker does no linear algebra; a single BLAS thread also makes its numpy
    # import a third cheaper.
    env["OMP_NUM_THREADS"] = "1"
    env["OPENBLAS_NUM_THREADS"] = "1"
    return env


def _receive_exactly(channel: socket.socket, size: int) -> bytes:
    data = b""
    while len(data) < size:
        chunk = channel.recv(size - len(data))
        if not chunk:
            raise ConnectionError("the LAMMPS fork server has exited")
        data += chunk
    return data


class _ForkServer:
    """The parent's handle on its fork server (module text)."""

    def __init__(self) -> None:
        own_end, server_end = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self._lock = threading.Lock()
        try:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "reference._lammps", "--fork-server",
                 str(server_end.fileno())],
                pass_fds=(server_end.fileno(),), stdin=subprocess.DEVNULL,
                env=_worker_environment())
        finally:
            server_end.close()
        self._socket = own_end

    def alive(self) -> bool:
        return self._process.poll() is None

    def fork(self, request_fd: int, reply_fd: int) -> int:
        """A new worker reading requests from ``request_fd`` and replying on ``reply_fd``;
        its process id."""
        with self._lock:
            socket.send_fds(self._socket, [b"f"], [request_fd, reply_fd])
            return int.from_bytes(_receive_exactly(self._socket, 8), "little")

    def cpu_seconds(self) -> float:
        """CPU time of the server and of every worker it has seen end."""
        with self._lock:
            self._socket.sendall(b"u")
            return float(np.frombuffer(_receive_exactly(self._socket, 8), dtype="<f8")[0])

    def close(self) -> None:
        self._socket.close()
        try:
            self._process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()


#: The fork servers by (process, worker environment): a forked copy of the parent starts
#: its own (the socket of its parent's is shared), and so does a parent whose environment
#: changed (``PYTHONPATH``, say), for the workers inherit the server's.
_servers: dict[tuple[int, tuple[tuple[str, str], ...]], _ForkServer] = {}
_server_lock = threading.Lock()


@atexit.register
def _close_servers() -> None:
    """End this process's fork servers (they would end anyway when its sockets close)."""
    for key, server in list(_servers.items()):
        if key[0] == os.getpid():
            with contextlib.suppress(Exception):
                server.close()


def _server_key() -> tuple[int, tuple[tuple[str, str], ...]]:
    return os.getpid(), tuple(sorted(_worker_environment().items()))


def _fork_server() -> _ForkServer:
    """The fork server for this process and environment, started (or started again,
    after it died) when needed."""
    key = _server_key()
    with _server_lock:
        server = _servers.get(key)
        if server is None or not server.alive():
            if server is not None:
                server.close()
            server = _servers[key] = _ForkServer()
        return server


def worker_cpu_seconds() -> float:
    """CPU seconds of this process's fork servers and the workers that have ended in
    them (0 without a server)."""
    pid = os.getpid()
    with _server_lock:
        servers = [server for key, server in _servers.items() if key[0] == pid]
    return sum(server.cpu_seconds() for server in servers if server.alive())


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


class Worker:
    """A worker process holding one LAMMPS instance; :meth:`call` runs a method in it."""

    def __init__(self) -> None:
        self._process: subprocess.Popen | None = None
        self._pid: int | None = None
        if not FORK_SERVER:
            self._process = subprocess.Popen(
                [sys.executable, "-m", "reference._lammps"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=_worker_environment(),
            )
            self._requests, self._replies = self._process.stdin, self._process.stdout
            return
        request_read, request_write = os.pipe()
        reply_read, reply_write = os.pipe()
        try:
            try:
                self._pid = _fork_server().fork(request_read, reply_write)
            except OSError:
                # A server that died since it was last used: start it again, once.
                self._pid = _fork_server().fork(request_read, reply_write)
        except BaseException:
            os.close(request_write)
            os.close(reply_read)
            raise
        finally:
            os.close(request_read)
            os.close(reply_write)
        self._requests = os.fdopen(request_write, "wb")
        self._replies = os.fdopen(reply_read, "rb")

    def _exit_status(self) -> str | None:
        """None while the worker runs, else what is known of how it ended."""
        if self._process is not None:
            code = self._process.poll()
            return None if code is None else f"status {code}"
        return None if _process_exists(self._pid) else "ended"

    def call(self, method: str, **keywords: Any) -> Any:
        """Run ``method`` of the worker's simulation; errors come back as exceptions."""
        status = self._exit_status()
        if status is not None:
            raise RuntimeError(f"the LAMMPS worker has exited ({status})")
        try:
            pickle.dump((method, keywords), self._requests, protocol=pickle.HIGHEST_PROTOCOL)
            self._requests.flush()
            reply = pickle.load(self._replies)
        except (BrokenPipeError, EOFError) as error:
            raise RuntimeError(f"the LAMMPS worker died during {method}: {error!r}") from None
        if reply[0] == "ok":
            return reply[1]
        _, kind, message = reply
        if kind == "InputError":
            raise InputError(message)
        if kind == "ValueError":
            raise ValueError(message)
        if kind == "LammpsUnavailableError":
            raise LammpsUnavailableError(message)
        raise RuntimeError(f"LAMMPS worker failed in {method}: {message}")

    def close(self) -> None:
        """End the worker (closing its input ends its loop) and wait for it to go."""
        with contextlib.suppress(OSError):
            self._requests.close()
        if self._process is not None:
            try:
                self._process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        elif self._pid is not None:
            # The fork server waits for its workers; a worker gone from the process
            # table has been waited for, so its CPU time is counted.
            deadline = time.monotonic() + 10.0
            while _process_exists(self._pid):
                if time.monotonic() > deadline:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(self._pid, signal.SIGKILL)
                    deadline = math.inf
                time.sleep(0.001)
        if not self._replies.closed:
            self._replies.close()

    def __del__(self) -> None:
        # At interpreter shutdown there is nothing left to report an error to.
        with contextlib.suppress(Exception):
            self.close()


# -- the worker's side ------------------------------------------------------------------


class Simulation:
    """The LAMMPS instance of one pile and the loops that drive it.

    ``params`` is the dict of :class:`reference.lammps.LammpsParameters` plus the
    derived quantities the parent computed (``time_step``, ``kn``, ``gamma_n``,
    ``box_top``, ``check_steps``, ...), so that the worker decides nothing.
    """

    def __init__(self) -> None:
        self.lmp = None
        self.p: dict[str, Any] = {}

    # -- building ----------------------------------------------------------------

    def _commands(self, text: str) -> None:
        for line in text.strip().splitlines():
            self.lmp.command(line.strip())

    def _contact_arguments(self) -> tuple[str, str]:
        """(pair_style line, the wall/gran model arguments) for the chosen contact law."""
        p = self.p
        kn, kt, gn, gt, mu = p["kn"], p["kt"], p["gamma_n"], p["gamma_t"], p["friction"]
        if p["rolling_friction"] > 0:
            # pair granular carries rolling resistance; "mass_velocity" damping is
            # the damping of gran/hooke/history (force -meff gamma_n v_n).
            # Hertz: "viscoelastic" scales the damping by the contact radius as
            # gran/hertz/history does.
            damping = "mass_velocity" if p["contact"] == "hooke" else "viscoelastic"
            normal = f"hooke {kn!r} {gn!r}" if p["contact"] == "hooke" else \
                f"hertz {kn!r} {gn!r}"
            model = (f"{normal} tangential linear_history {kt!r} {gt / gn!r} {mu!r} "
                     f"rolling sds {p['k_roll']!r} {p['gamma_roll']!r} "
                     f"{p['rolling_friction']!r} damping {damping}")
            return ("pair_style granular", f"pair_coeff * * {model}"), f"granular {model}"
        style = "gran/hooke/history" if p["contact"] == "hooke" else "gran/hertz/history"
        coefficients = f"{kn!r} {kt!r} {gn!r} {gt!r} {mu!r} 1"
        return (f"pair_style {style} {coefficients}", "pair_coeff * *"), \
            f"{style.removeprefix('gran/')} {coefficients}"

    def _settings(self) -> None:
        """Everything a restart file does not hold: neighbours, fixes, time step."""
        p = self.p
        _, wall_model = self._contact_arguments()
        diameter = 2.0 * p["radius_max"]
        side_walls = ""
        if p["boundary"] == "walls":
            side_walls = f"fix sidewalls all wall/gran {wall_model} xplane 0.0 {p['width']!r}"
        self._commands(f"""
            comm_modify vel yes
            neighbor {p['skin'] * diameter!r} bin
            neigh_modify delay 0 every 1 check yes exclude type 1 3 exclude type 2 3 exclude type 3 3
            fix integrate mobile nve/sphere disc
            fix freeze floor freeze
            fix floorwall all wall/gran {wall_model} yplane 0.0 NULL
            {side_walls}
            fix gravity all gravity {p['gravity']!r} vector 0 -1 0
            fix plane all enforce2d
            timestep {p['time_step']!r}
            thermo 0
        """)
        self._define_halt()

    def _define_halt(self) -> None:
        """A halt at the first check where the rest test can change anything.

        Between two checks that find a mobile disc faster than the rest speed
        and none touching the floor, the rest test of :meth:`relax` does
        nothing (no disc to freeze, no quiet span to start).  LAMMPS finds the
        first check that is not of that kind itself (``fix halt`` every
        ``check_steps``, on the same reductions in the same double
        arithmetic: ``vx*vx + vy*vy`` and ``y < radius`` of the mobile discs),
        so the moving part of a relaxation is one ``run`` instead of one per
        check.  Disarmed (``halt_armed`` 0) outside that part.
        """
        p = self.p
        rest_speed_sq = p["rest_speed_abs"] ** 2
        self._commands(f"""
            variable speed_sq atom (type=={TYPE_MOBILE})*(vx*vx+vy*vy)
            variable touching atom (type=={TYPE_MOBILE})*(y<radius)
            compute fastest all reduce max v_speed_sq
            compute touching all reduce max v_touching
            variable halt_armed equal 0
            variable halt_now equal v_halt_armed*((c_touching>0)||(c_fastest<{rest_speed_sq!r}))
            fix halt_at_check all halt {p['check_steps']} v_halt_now != 0.0 error continue message no
        """)

    def start(self, params: dict[str, Any]) -> None:
        """An empty bin: box, contact law, fixes."""
        self.p = params
        self.lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        p = params
        x_boundary = "p" if p["boundary"] == "periodic" else "f"
        pair_style, pair_coeff = self._contact_arguments()[0]
        # The box reaches below the floor by a diameter so that a disc pressed
        # into the floor wall stays inside it.
        self._commands(f"""
            units lj
            dimension 2
            atom_style sphere
            atom_modify map array
            boundary {x_boundary} f p
            region box block 0.0 {p['width']!r} {-2.0 * p['radius_max']!r} {p['box_top']!r} -0.5 0.5
            create_box 3 box
            {pair_style}
            {pair_coeff}
            group mobile type 1
            group floor type 2
        """)
        self._settings()
        self._first_run = True

    def restore(self, params: dict[str, Any], restart: bytes) -> None:
        """The bin saved by :meth:`write_restart`, in a fresh instance (the old one closed)."""
        if self.lmp is not None:
            self.lmp.close()
        self.p = params
        self.lmp = load_lammps()(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "pile.restart"
            path.write_bytes(restart)
            self.lmp.command(f"read_restart {path}")
        self._settings()
        self._first_run = True

    def write_restart(self) -> bytes:
        """The LAMMPS restart file (positions, velocities, spins, contact history)."""
        with tempfile.TemporaryDirectory() as folder:
            path = Path(folder) / "pile.restart"
            self.lmp.command(f"write_restart {path}")
            return path.read_bytes()

    # -- state -------------------------------------------------------------------

    def _local(self, name: str) -> np.ndarray:
        """A per-atom array of the owned atoms (LAMMPS may hand out ghosts too)."""
        nlocal = self.lmp.extract_global("nlocal")
        return self.lmp.numpy.extract_atom(name)[:nlocal]

    def _by_id(self, name: str) -> np.ndarray:
        order = np.argsort(self._local("id"))
        return np.array(self._local(name))[order]

    def state(self) -> dict[str, np.ndarray]:
        """Centres (x wrapped into [0, L)), radii, types and velocities, by atom id."""
        n = self.lmp.get_natoms()
        if n == 0:
            empty = np.zeros(0)
            return {"x": empty, "y": empty, "radius": empty,
                    "type": np.zeros(0, np.int64), "v": np.zeros((0, 2))}
        position = self._by_id("x")
        x = position[:, 0].copy()
        if self.p["boundary"] == "periodic":
            width = self.p["width"]
            x = np.mod(x, width)
            x[x >= width] -= width
        return {
            "x": x,
            "y": position[:, 1].copy(),
            "radius": self._by_id("radius").copy(),
            "type": self._by_id("type").astype(np.int64),
            "v": self._by_id("v")[:, :2].copy(),
        }

    def _regroup(self) -> None:
        self._commands("""
            group mobile clear
            group mobile type 1
            group floor clear
            group floor type 2
        """)

    def _place(self, index: int, x0: float, radius: float | None = None,
               notch: bool = False) -> tuple[float, float]:
        """Where disc ``index`` (absent or new) is released from ``x0``, at rest:
        ``drop_gap`` above the first disc below ``x0``, or with ``notch`` above where
        falling and rolling over hard discs takes it (:mod:`reference.landing`).
        ``radius`` defaults to the disc's own (an absent disc keeps its radius)."""
        state = self.state()
        present = state["type"] != TYPE_ABSENT
        if index < present.size:
            present[index] = False
            if radius is None:
                radius = float(state["radius"][index])
        gap = self.p["drop_gap"] * 2.0 * self.p["radius_max"]
        period = self.p["width"] if self.p["boundary"] == "periodic" else None
        if notch:
            x0, y0 = landing_position(
                state["x"][present], state["y"][present], state["radius"][present], x0,
                radius, width=self.p["width"], periodic=period is not None)
            y0 += gap
        elif self.p.get("dispersed"):
            # Contact at the sum of the radii; the gap a fraction of the largest diameter.
            y0 = top_contact_height(state["x"][present], state["y"][present], x0, radius,
                                    period, radii=state["radius"][present]) + gap
        else:
            reach = 0.5 * (radius + self.p["radius_max"])
            y0 = top_contact_height(state["x"][present], state["y"][present], x0, reach, period)
            y0 += gap + radius - reach
        if y0 + radius > self.p["box_top"]:
            raise RuntimeError(f"the pile reached the top of the LAMMPS box ({self.p['box_top']})")
        return x0, y0

    def add_discs(self, x0: list[float], radius: list[float], mass: list[float]) -> None:
        """Release new discs at rest above the pile at ``x0`` (ids follow on)."""
        for x_drop, r_new, m_new in zip(x0, radius, mass, strict=True):
            index = self.lmp.get_natoms()
            x_new, y_new = self._place(index, x_drop, r_new)
            atom = index + 1
            self._commands(f"""
                create_atoms 1 single {x_new!r} {y_new!r} 0.0
                set atom {atom} diameter {2.0 * r_new!r}
                set atom {atom} mass {m_new!r}
            """)
        self._regroup()
        self._first_run = True

    def add_discs_at(self, x: list[float], y: list[float], frozen: list[bool],
                     radius: list[float], mass: list[float]) -> None:
        """Place discs by hand, at rest (frozen ones on the floor)."""
        for x_new, y_new, stuck, r_new, m_new in zip(x, y, frozen, radius, mass, strict=True):
            atom = self.lmp.get_natoms() + 1
            self._commands(f"""
                create_atoms {TYPE_FROZEN if stuck else TYPE_MOBILE} single {x_new!r} {y_new!r} 0.0
                set atom {atom} diameter {2.0 * r_new!r}
                set atom {atom} mass {m_new!r}
            """)
        self._regroup()
        self._first_run = True

    def take_out(self, index: int) -> None:
        """Disc ``index`` leaves the bin: no contacts, not integrated, at rest."""
        atom = index + 1
        self._commands(f"""
            set atom {atom} type {TYPE_ABSENT}
            set atom {atom} vx 0.0 vy 0.0 omega 0.0 0.0 0.0
        """)
        self._regroup()
        self._first_run = True

    def drop(self, index: int, x0: float) -> None:
        """Put the absent disc ``index`` back on the pile from ``x0``, at rest
        (``redeposit``: above its notch, or above the first disc below ``x0``)."""
        x_new, y_new = self._place(index, x0, notch=self.p["redeposit"] == "notch")
        atom = index + 1
        self._commands(f"""
            set atom {atom} x {x_new!r} y {y_new!r}
            set atom {atom} type {TYPE_MOBILE}
            set atom {atom} vx 0.0 vy 0.0 omega 0.0 0.0 0.0
        """)
        self._regroup()
        self._first_run = True

    # -- relaxation --------------------------------------------------------------

    def _run(self, steps: int) -> None:
        # After a restart, a new atom, a type change or a jump in position the
        # neighbour lists and forces must be rebuilt ("pre yes"); within a
        # relaxation they are kept, so a chunked run equals one long run.
        pre = "yes" if self._first_run else "no"
        self.lmp.command(f"run {steps} pre {pre} post no")
        self._first_run = False

    def _owned(self) -> dict[str, np.ndarray]:
        """Views of the per-atom arrays of the owned atoms, fetched once per check."""
        nlocal = self.lmp.extract_global("nlocal")
        extract = self.lmp.numpy.extract_atom
        return {name: extract(name)[:nlocal] for name in ("id", "type", "x", "v", "radius")}

    def _freeze_touching(self, atoms: dict[str, np.ndarray]) -> bool:
        """Freeze every mobile disc that touches the floor (centre below its radius)."""
        touching = np.flatnonzero((atoms["type"] == TYPE_MOBILE) &
                                  (atoms["x"][:, 1] < atoms["radius"]))
        if touching.size == 0:
            return False
        for atom, r_atom in sorted(zip(atoms["id"][touching].tolist(),
                                       atoms["radius"][touching].tolist(), strict=True)):
            # Frozen touching the floor, centre at y = R (as the paper's floor
            # discs), not at the depth it had pressed into the floor wall.
            self._commands(f"""
                set atom {atom} type {TYPE_FROZEN}
                set atom {atom} y {r_atom!r}
                set atom {atom} vx 0.0 vy 0.0 omega 0.0 0.0 0.0
            """)
        self._regroup()
        return True

    def relax(self) -> dict[str, Any]:
        """Step until rest or ``max_settle_steps``.

        Every ``check_steps`` steps: freeze discs touching the floor, then test
        the mobile discs.  The bin is at rest at check ``t0`` when every check in
        ``[t0, t0 + rest_steps]`` finds every mobile disc slower than
        ``rest_speed`` and no mobile disc farther than ``rest_speed * rest_time``
        from where it was at ``t0``.  Returns steps simulated, the lifetime
        (steps until ``t0``) and whether rest was reached.  Outside a quiet
        span the run goes on inside LAMMPS up to the next check that can
        freeze a disc or start a quiet span (:meth:`_define_halt`): the same
        checks, the same bits, a fraction of the calls.
        """
        p = self.p
        check, rest_steps, max_steps = p["check_steps"], p["rest_steps"], p["max_settle_steps"]
        rest_speed_sq = p["rest_speed_abs"] ** 2
        rest_distance_sq = (p["rest_speed_abs"] * rest_steps * p["time_step"]) ** 2
        steps = 0
        quiet_since = None
        anchor = None
        at_rest = False
        # The halt's checks fall on multiples of check_steps of LAMMPS's step
        # counter; a relaxation starts on one unless advance() ran in between.
        start = int(self.lmp.extract_global("ntimestep"))
        aligned = start % check == 0 and p.get("halt_between_checks", True)
        while True:
            # The first check is at step 0, so that a relaxation in which
            # nothing moves has lifetime 0.
            atoms = self._owned()
            if steps > 0 and self._freeze_touching(atoms):
                atoms = self._owned()
            mobile = atoms["type"] == TYPE_MOBILE
            velocity = atoms["v"][mobile, :2]
            position = atoms["x"][mobile, :2]
            mobile_ids = atoms["id"][mobile]
            order = np.argsort(mobile_ids)
            position, mobile_ids = position[order], mobile_ids[order]
            quiet = velocity.size == 0 or float(np.max(np.sum(velocity**2, axis=1))) < \
                rest_speed_sq
            if quiet and quiet_since is not None and np.array_equal(anchor[0], mobile_ids):
                shift = position - anchor[1]
                if p["boundary"] == "periodic":
                    shift[:, 0] -= p["width"] * np.round(shift[:, 0] / p["width"])
                quiet = shift.size == 0 or float(np.max(np.sum(shift**2, axis=1))) <= \
                    rest_distance_sq
            elif quiet and quiet_since is not None:
                quiet = False  # a disc froze: the quiet span starts again
            if not quiet:
                quiet_since = None
            elif quiet_since is None:
                quiet_since = steps
                anchor = (mobile_ids.copy(), position.copy())
            if quiet_since is not None and steps - quiet_since >= rest_steps:
                at_rest = True
                break
            if steps >= max_steps:
                break
            if quiet_since is None and aligned:
                # Moving: run to the next check the rest test acts on.
                self.lmp.command("variable halt_armed equal 1")
                self._run(max_steps - steps)
                self.lmp.command("variable halt_armed equal 0")
                steps = int(self.lmp.extract_global("ntimestep")) - start
            else:
                self._run(check)
                steps += check
        lifetime = quiet_since if at_rest else steps
        return {"steps": steps, "lifetime": lifetime, "at_rest": at_rest}

    def advance(self, steps: int) -> None:
        """Run ``steps`` steps without any check (tests: drift after rest)."""
        self._run(int(steps))

    def avalanche(self, index: int, x0: float) -> dict[str, Any]:
        """Take disc ``index`` out, relax, read the state, re-drop it at ``x0``, relax."""
        self.take_out(index)
        first = self.relax()
        after_avalanche = self.state()
        self.drop(index, x0)
        second = self.relax()
        return {"avalanche": first, "redeposit": second, "after_avalanche": after_avalanche,
                "after_redeposit": self.state()}


def _serve(requests, channel) -> None:
    """The worker's loop: pickled requests from ``requests``, replies on ``channel``."""
    simulation = Simulation()
    while True:
        try:
            method, keywords = pickle.load(requests)
        except EOFError:
            return
        try:
            if method.startswith("_") or not hasattr(simulation, method):
                raise RuntimeError(f"no worker method {method!r}")
            reply = ("ok", getattr(simulation, method)(**keywords))
        except (ValueError, LammpsUnavailableError) as error:
            reply = ("error", type(error).__name__, str(error))
        except Exception as error:  # noqa: BLE001 - a bug: its traceback goes back whole
            reply = ("error", type(error).__name__,
                     f"{error}\n{traceback.format_exc()}")
        pickle.dump(reply, channel, protocol=pickle.HIGHEST_PROTOCOL)
        channel.flush()


def _reap(signum, frame) -> None:
    """Wait for every ended worker, so that its CPU time counts as the server's children's."""
    del signum, frame
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return


def _run_forked_worker(server: socket.socket, request_fd: int, reply_fd: int) -> None:
    """The forked child: serve one pile, then leave without the server's clean-up."""
    status = 1
    try:
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        server.close()
        with os.fdopen(request_fd, "rb") as requests, os.fdopen(reply_fd, "wb") as channel:
            _serve(requests, channel)
        status = 0
    except BaseException:  # noqa: BLE001 - the child must never return into the server
        traceback.print_exc()
    finally:
        sys.stderr.flush()
        os._exit(status)


def _fork_server_loop(fd: int) -> None:
    """The fork server (module text): a fork per request, until the parent goes."""
    server = socket.socket(fileno=fd)
    os.dup2(2, 1)  # nothing printed may reach a channel
    with contextlib.suppress(LammpsUnavailableError):
        load_lammps()  # a worker that cannot load it says so when asked to start
    signal.signal(signal.SIGCHLD, _reap)
    while True:
        try:
            message, fds, _, _ = socket.recv_fds(server, 1, 2)
        except ConnectionError:
            return
        if not message:
            return  # the parent closed its end
        if message == b"u":
            own = os.times()
            server.sendall(np.array([own.user + own.system + own.children_user
                                     + own.children_system], dtype="<f8").tobytes())
            continue
        pid = os.fork()
        if pid == 0:
            _run_forked_worker(server, *fds)
        for descriptor in fds:
            os.close(descriptor)
        server.sendall(pid.to_bytes(8, "little"))


if __name__ == "__main__":
    if sys.argv[1:2] == ["--fork-server"]:
        _fork_server_loop(int(sys.argv[2]))
    else:
        reply_channel = os.fdopen(os.dup(1), "wb")
        os.dup2(2, 1)  # anything printed by LAMMPS or Python goes to standard error
        _serve(sys.stdin.buffer, reply_channel)
