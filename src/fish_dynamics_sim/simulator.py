"""Running the fish: state set-up, the integrator loop on either backend, and trajectories.

The integrator is Verwer's ROS2, a second-order L-stable Rosenbrock-W method whose linear
solves treat the PD joint torques implicitly (:func:`dynamics_numpy.ros2_step`). The fin's
tiny inertia against K_d makes the system stiff; explicit RK4 diverges at a 1 ms step,
ROS2 is stable and within 1 % of a ten times finer run at the default 1 ms (see the tests
and ``benchmarks/bench_sim.py``).

The tank's walls are part of each fish's model (:class:`~fish_dynamics_sim.model.Walls`); the
simulator counts the **wall contacts**: every time a link goes from free to touching a wall
(the step found a point of its surface in the wall). A link that touches stays
touching until all its surface is ``CONTACT_RELEASE_M`` (1 mm) clear of every wall, so a
link resting on a wall counts once, and a tail beating against it once per beat.

The joints' servos are part of each fish's model too (:class:`~fish_dynamics_sim.model.Servos`,
off by default). A servo with a speed limit has a commanded position of its own, the
**reference** r that its PD acts on: it starts at the joint's angle (at :meth:`Simulator.reset`)
and is kept between runs like the state. The simulator records it (the target itself for a
servo without a speed limit) and counts the steps in which it was held back from its target
(``speed_limited_steps``).
"""

import os
import time
from dataclasses import dataclass

import numpy as np

from fish_dynamics_sim import dynamics_numba, dynamics_numpy
from fish_dynamics_sim.dynamics_numpy import CONTACT_RELEASE_M
from fish_dynamics_sim.errors import SimulationError
from fish_dynamics_sim.model import FishModel, model_order, model_to_wire_joints
from fish_msgs_py.robot import PROTOTYPE

#: Default integration step, s.
DEFAULT_DT = 0.001
#: Default pose of ``fish_head`` in ``tank``: the centre of the prototype's 3.0 x 2.0 m tank,
#: heading +x.
DEFAULT_POSE = (*PROTOTYPE.tank.centre, 0.0)


def backend_name(backend='auto'):
    """Resolve ``'auto'`` to ``'numba'`` when numba is installed, else ``'numpy'``.

    ``FISH_SIM_BACKEND`` in the environment overrides ``'auto'``.
    """
    if backend == 'auto':
        backend = os.environ.get('FISH_SIM_BACKEND', 'auto')
    if backend == 'auto':
        return 'numba' if dynamics_numba.AVAILABLE else 'numpy'
    if backend not in ('numba', 'numpy'):
        raise SimulationError(f"backend must be 'auto', 'numba' or 'numpy', not {backend!r}")
    if backend == 'numba' and not dynamics_numba.AVAILABLE:
        raise SimulationError(
            'backend numba asked for, but numba is not installed: '
            'pip install numba (or use the numpy backend)'
        )
    return backend


def initial_state(model, pose=DEFAULT_POSE, joint_angles=None):
    """State y of a fish at rest with ``fish_head`` at ``pose`` = (x, y, yaw) in ``tank``.

    Args:
        joint_angles: wire-order joint angles of the initial body shape (default straight).
    """
    x, y, yaw = (float(v) for v in pose)
    n = model.n
    phi = np.zeros(n - 1) if joint_angles is None else model_order(joint_angles)
    # theta_(n-1) is the head; theta_i = theta_(i+1) + phi_i going back to the tail
    theta = np.empty(n)
    theta[n - 1] = yaw
    for i in range(n - 2, -1, -1):
        theta[i] = theta[i + 1] + phi[i]
    X, Y = model.link_positions(theta, np.zeros(2))
    p = np.array([x - X[n - 1], y - Y[n - 1]])
    return np.concatenate([theta, p, np.zeros(n + 2)])


@dataclass
class Trajectory:
    """Recorded states of a batch of fish.

    Attributes:
        t: (R,) times, s.
        y: (N, R, 2n+4) states in model order.
        u: (N, R, n-1) joint torques in model order, N m.
        models: the N :class:`FishModel`.
        wall_contacts: (N,) wall contacts during the run (see the module doc).
        references: (N, R, n-1) the servos' references in model order, rad (the joint
            targets where no speed limit is on).
        speed_limited_steps: (N, n-1) steps of the run in which a servo's reference was held
            back from its target by its speed limit, model order.
        steps: integration steps the run made.
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    models: list
    wall_contacts: np.ndarray = None
    references: np.ndarray = None
    speed_limited_steps: np.ndarray = None
    steps: int = 0

    def __post_init__(self):
        if self.wall_contacts is None:
            self.wall_contacts = np.zeros(len(self.models), dtype=np.int64)
        if self.references is None:
            self.references = np.full(self.u.shape, np.nan)
        if self.speed_limited_steps is None:
            self.speed_limited_steps = np.zeros(
                (len(self.models), self.u.shape[2]), dtype=np.int64
            )

    @property
    def n(self):
        return self.models[0].n

    def _part(self, a, b):
        return self.y[:, :, a:b]

    @property
    def theta(self):
        return self._part(0, self.n)

    @property
    def cm(self):
        """(N, R, 2) centre of mass in ``tank``, m."""
        return self._part(self.n, self.n + 2)

    @property
    def dtheta(self):
        return self._part(self.n + 2, 2 * self.n + 2)

    @property
    def cm_velocity(self):
        return self._part(2 * self.n + 2, 2 * self.n + 4)

    def link_positions(self):
        """X, Y (N, R, n) of the link centres, head first."""
        X = np.empty(self.theta.shape)
        Y = np.empty(self.theta.shape)
        for f, mdl in enumerate(self.models):
            X[f], Y[f] = mdl.link_positions(self.theta[f], self.cm[f])
        return X[..., ::-1], Y[..., ::-1]

    def wall_clearance(self):
        """(N, R, n) the gap of each link's surface to the nearest wall, head first, m
        (negative: into the wall; see FishModel.wall_clearance)."""
        out = np.empty(self.theta.shape)
        for f, mdl in enumerate(self.models):
            out[f] = mdl.wall_clearance(self.theta[f], self.cm[f])
        return out[..., ::-1]

    def link_angles(self):
        """(N, R, n) link headings, head first, rad (unwrapped in time)."""
        return self.theta[..., ::-1]

    def head_pose(self):
        """(N, R, 3): x, y of the head centre (``fish_head``) and its heading, unwrapped."""
        X, Y = self.link_positions()
        return np.stack([X[..., 0], Y[..., 0], self.link_angles()[..., 0]], axis=-1)

    def joint_angles(self):
        """(N, R, n-1) joint angles, wire order (joint_1 first), rad."""
        th = self.theta
        return model_to_wire_joints(th[..., :-1] - th[..., 1:])

    def joint_rates(self):
        w = self.dtheta
        return model_to_wire_joints(w[..., :-1] - w[..., 1:])

    def joint_torques(self):
        """(N, R, n-1) PD torques, wire order, N m."""
        return model_to_wire_joints(self.u)

    def joint_references(self):
        """(N, R, n-1) the servos' references (the rate-limited targets the PD acts on),
        wire order, rad."""
        return model_to_wire_joints(self.references)

    def speed_limited_share(self):
        """(N, n-1) the share of the run's steps each servo spent at its speed limit, wire
        order."""
        return model_to_wire_joints(self.speed_limited_steps / max(self.steps, 1))

    def head_velocity(self):
        """(N, R, 2) velocity of the head centre in ``tank``, m/s."""
        out = np.empty(self.cm.shape)
        for f, mdl in enumerate(self.models):
            dX, dY = mdl.link_velocities(self.theta[f], self.dtheta[f], self.cm_velocity[f])
            out[f, :, 0], out[f, :, 1] = dX[..., -1], dY[..., -1]
        return out

    def forward_speed(self):
        """(N, R) CM velocity along the head's heading, m/s."""
        yaw = self.link_angles()[..., 0]
        v = self.cm_velocity
        return v[..., 0] * np.cos(yaw) + v[..., 1] * np.sin(yaw)

    def yaw_rate(self):
        """(N, R) the head's angular rate, rad/s (CCW positive)."""
        return self.dtheta[..., -1]

    def angular_momentum(self):
        """(N, R) angular momentum about the CM, kg m^2/s (CCW positive)."""
        out = np.empty((len(self.models), self.t.size))
        for f, mdl in enumerate(self.models):
            th, w, p, dp = self.theta[f], self.dtheta[f], self.cm[f], self.cm_velocity[f]
            X, Y = mdl.link_positions(th, p)
            dX, dY = mdl.link_velocities(th, w, dp)
            rx, ry = X - p[:, :1], Y - p[:, 1:]
            vx, vy = dX - dp[:, :1], dY - dp[:, 1:]
            out[f] = (mdl.m * (rx * vy - ry * vx)).sum(axis=1) + (w * mdl.J).sum(axis=1)
        return out

    def hydrodynamic_moment(self):
        """(N, R) moment of all fluid forces and torques about the CM, N m (CCW positive).

        The paper's Fig. 14 (there, clockwise is positive).
        """
        out = np.empty((len(self.models), self.t.size))
        for f, mdl in enumerate(self.models):
            P = dynamics_numpy.pack([mdl])
            y, u = self.y[f], self.u[f]
            P = {k: np.repeat(v, y.shape[0], axis=0) for k, v in P.items()}
            q2 = dynamics_numpy.accelerations(y, u, P)
            n = mdl.n
            th, w, p, dp = y[:, :n], y[:, n + 2 : 2 * n + 2], y[:, n : n + 2], y[:, 2 * n + 2 :]
            s, c, dX, dY = dynamics_numpy.kinematics(th, w, dp, P)
            fx, fy = dynamics_numpy.drag_forces(s, c, dX, dY, P)
            # added mass: -mu (a_n + theta' t.V) n with a_n the links' normal acceleration
            d2 = w * w
            ax = np.einsum('ij,rj->ri', mdl.Kt, c * d2 + s * q2[:, :n]) + q2[:, n : n + 1]
            ay = np.einsum('ij,rj->ri', mdl.Kt, s * d2 - c * q2[:, :n]) + q2[:, n + 1 :]
            a_n = -s * ax + c * ay + w * (c * mdl.current[0] + s * mdl.current[1])
            fx = fx + mdl.mu_n * a_n * s
            fy = fy - mdl.mu_n * a_n * c
            X, Y = mdl.link_positions(th, p)
            rx, ry = X - p[:, :1], Y - p[:, 1:]
            tau = -mdl.lambda1 * q2[:, :n] - mdl.lambda2 * w - mdl.lambda3 * np.abs(w) * w
            out[f] = (rx * fy - ry * fx).sum(axis=1) + tau.sum(axis=1)
        return out


class Simulator:
    """A batch of fish integrated together (one fish is a batch of one).

    Args:
        models: a :class:`FishModel` or a list (same number of links).
        dt: integration step, s.
        backend: ``'auto'`` (numba if installed), ``'numba'`` or ``'numpy'``.
        poses: initial ``fish_head`` pose(s) (x, y, yaw).
        parallel: spread a batch over all cores (numba backend).
        kernel: ``'serial'`` or ``'parallel'``: the numba loop to run whatever the batch's
            size (default: parallel for a batch of several with ``parallel``); a part of a
            batch run elsewhere takes the whole batch's (see dynamics_numba.integrate).
    """

    def __init__(
        self,
        models=None,
        dt=DEFAULT_DT,
        backend='auto',
        poses=DEFAULT_POSE,
        parallel=True,
        kernel=None,
    ):
        if models is None:
            models = FishModel()
        self.models = [models] if isinstance(models, FishModel) else list(models)
        if not self.models:
            raise SimulationError('a simulator needs at least one fish')
        if not (np.isfinite(dt) and 0 < dt <= 0.05):
            raise SimulationError(f'dt must be > 0 and <= 0.05 s, received {dt}')
        self.dt = float(dt)
        self.backend = backend_name(backend)
        self.parallel = parallel
        if kernel is not None and kernel not in dynamics_numba.KERNELS:
            raise SimulationError(
                f'kernel must be one of {", ".join(dynamics_numba.KERNELS)}, not {kernel!r}'
            )
        self.kernel = kernel
        self.P = dynamics_numpy.pack(self.models)
        self._pd = dynamics_numpy.pd_matrices(self.P) if self.backend == 'numpy' else None
        self.time = 0.0
        self.reset(poses)

    @property
    def n_fish(self):
        return len(self.models)

    @property
    def kernel_to_run(self):
        """The numba kernel this batch runs (``'serial'`` or ``'parallel'``), or None on the
        numpy backend."""
        if self.backend != 'numba':
            return None
        return dynamics_numba.kernel_for(self.n_fish, self.parallel, self.kernel)

    def needs_compile(self):
        """True when :meth:`warm_up` (the first run) will compile its numba kernel: numba's
        cache does not hold it (see dynamics_numba.in_cache; its expected seconds are
        ``dynamics_numba.COMPILE_S[self.kernel_to_run]``)."""
        kernel = self.kernel_to_run
        return kernel is not None and dynamics_numba.in_cache(kernel) is False

    def warm_up(self, say=None):
        """Compile the numba kernels now (seconds on a fresh install, cached after) with a
        run of no steps, so that timing and real-time stepping start without it.

        Args:
            say: called with a line before and after a compile (not when the kernel loads
                from the cache): ``fish up`` waits while a node says it compiles.
        """
        if say is not None and self.needs_compile():
            kernel, start = self.kernel_to_run, time.monotonic()
            say(dynamics_numba.compiling_notice(kernel))
            self.warm_up()
            say(
                f'{dynamics_numba.COMPILED_NOTICE} ({kernel} loop) in '
                f'{time.monotonic() - start:.0f} s, into the cache'
            )
            return
        saved = self.y.copy(), self.time, self.servo_reference.copy()
        targets = np.zeros((1, self.n_joints))
        self.run(np.array([self.time]), targets, 0.0)
        if self.n_fish > 1:
            self.run(np.array([self.time]), targets, self.dt)
        self.y, self.time, self.servo_reference = saved

    @property
    def n_joints(self):
        return self.models[0].n_joints

    @property
    def links_touching(self):
        """(N,) how many links of each fish touch a wall now."""
        return self.touching.sum(axis=1)

    def reset(self, poses=DEFAULT_POSE, joint_angles=None):
        """Put every fish at rest at its pose; time back to 0, the wall contacts to 0.

        A fish with walls must lie wholly inside its tank."""
        poses = np.asarray(poses, dtype=float)
        if poses.ndim == 1:
            poses = np.broadcast_to(poses, (self.n_fish, 3))
        if poses.shape != (self.n_fish, 3) or not np.all(np.isfinite(poses)):
            raise SimulationError(f'poses must be finite (x, y, yaw) per fish, got {poses}')
        y = np.ascontiguousarray(
            np.stack(
                [
                    initial_state(m, pose, joint_angles)
                    for m, pose in zip(self.models, poses, strict=True)
                ]
            )
        )
        for f, mdl in enumerate(self.models):
            if not mdl.walls.walls:
                continue
            n = mdl.n
            gap = mdl.wall_clearance(y[f, :n], y[f, n : n + 2])[::-1]  # head first
            if gap.min() < 0:
                link = int(np.argmin(gap))
                raise SimulationError(
                    f'fish {f} at (x, y, yaw) = {tuple(float(v) for v in poses[f])} reaches '
                    f'{-gap[link] * 1e3:.1f} mm into a wall of its {mdl.walls.tank_length_m:g}'
                    f' x {mdl.walls.tank_width_m:g} m tank (link {link}, head first): start '
                    'it inside the tank, or turn the walls off'
                )
        self.y = y
        n = self.models[0].n
        # the servos start where their joints are (model order)
        self.servo_reference = np.ascontiguousarray(y[:, : n - 1] - y[:, 1:n])
        self.touching = np.zeros((self.n_fish, n), dtype=np.int8)
        self.wall_contacts = np.zeros(self.n_fish, dtype=np.int64)
        self.time = 0.0

    def run(self, times, tables, duration, record_dt=0.01, table_index=None, raise_on_error=True):
        """Integrate for ``duration`` s following joint-target series.

        Args:
            times: (T,) sample times of the targets, s (absolute, same clock as ``time``).
            tables: (T, n-1) or (K, T, n-1) wire-order joint targets, rad.
            table_index: which table each fish follows (default: table f for fish f, or
                table 0 for all when there is one).
            record_dt: recording interval, s (rounded to whole steps).
            raise_on_error: raise :class:`SimulationError` when a fish goes non-finite;
                with False, run on and mark it in the trajectory's ``failed`` (N,) (a fit
                or a search counts it as infeasible; the others' rows are good).

        Returns:
            :class:`Trajectory` from the current time to the end, first sample included.
        """
        times = np.ascontiguousarray(times, dtype=float)
        tables = np.asarray(tables, dtype=float)
        if tables.ndim == 2:
            tables = tables[None]
        if tables.shape[1] != times.size or tables.shape[2] != self.n_joints:
            raise SimulationError(
                f'targets must be (T, {self.n_joints}) for T = {times.size} times; got '
                f'{tables.shape[1:]}'
            )
        if not (np.all(np.isfinite(tables)) and np.all(np.isfinite(times))):
            raise SimulationError('joint targets hold a non-finite value')
        if table_index is None:
            table_index = (
                np.zeros(self.n_fish, dtype=np.int64)
                if tables.shape[0] == 1
                else np.arange(self.n_fish)
            )
        table_index = np.ascontiguousarray(table_index, dtype=np.int64)
        if table_index.shape != (self.n_fish,) or table_index.max() >= tables.shape[0]:
            raise SimulationError('table_index must name a table for every fish')
        tables_model = np.ascontiguousarray(model_order(tables))
        n_steps = int(round(duration / self.dt))
        every = max(1, int(round(record_dt / self.dt)))
        t0 = self.time
        if self.backend == 'numba':
            rec_y, rec_u, status, fail, contacts, rec_r, limited = dynamics_numba.integrate(
                self.y,
                times,
                tables_model,
                table_index,
                self.P,
                t0,
                self.dt,
                n_steps,
                every,
                parallel=self.parallel,
                touching=self.touching,
                reference=self.servo_reference,
                kernel=self.kernel,
            )
        else:
            rec_y, rec_u, status, fail, contacts, rec_r, limited = self._run_numpy(
                times, tables_model, table_index, t0, n_steps, every
            )
        self.wall_contacts += contacts
        bad = np.nonzero(status != dynamics_numba.OK)[0]
        if bad.size and raise_on_error:
            f = int(bad[0])
            raise SimulationError(
                f'fish {f} went non-finite at t = {t0 + fail[f] * self.dt:.4f} s: the '
                f'integration diverged. Lower K_p or K_d, or the step dt (now {self.dt} s), '
                f'or check the joint targets.'
            )
        self.time = t0 + n_steps * self.dt
        n_rec = n_steps // every + 1
        t = t0 + np.arange(n_rec) * every * self.dt
        traj = Trajectory(
            t=t,
            y=rec_y[:, :n_rec],
            u=rec_u[:, :n_rec],
            models=self.models,
            wall_contacts=contacts,
            references=rec_r[:, :n_rec],
            speed_limited_steps=limited,
            steps=n_steps,
        )
        traj.failed = status != dynamics_numba.OK  # only with raise_on_error=False
        return traj

    def _run_numpy(self, times, tables, table_index, t0, n_steps, every):
        N, dim = self.y.shape
        n_rec = n_steps // every + 1
        rec_y = np.zeros((N, n_rec, dim))
        rec_u = np.zeros((N, n_rec, self.n_joints))
        rec_r = np.zeros((N, n_rec, self.n_joints))
        status = np.zeros(N, dtype=np.int64)
        fail = np.zeros(N, dtype=np.int64)
        contacts = np.zeros(N, dtype=np.int64)
        limited = np.zeros((N, self.n_joints), dtype=np.int64)
        per_fish = tables[table_index]  # (N, T, n-1)
        speed = self.P['servo_speed']
        slewed = np.isfinite(speed)  # the servos with a speed limit
        ref = self.servo_reference

        def targets_at(t):
            i = np.clip(np.searchsorted(times, t, side='right') - 1, 0, times.size - 1)
            j = min(i + 1, times.size - 1)
            w = 0.0 if j == i else np.clip((t - times[i]) / (times[j] - times[i]), 0.0, 1.0)
            return (1 - w) * per_fish[:, i] + w * per_fish[:, j]

        n = self.models[0].n
        y = self.y

        def torques(y, reference):
            return dynamics_numpy.joint_torques(
                y[:, :n], y[:, n + 2 : 2 * n + 2], reference, self.P
            )

        r0 = np.where(slewed, ref, targets_at(t0))
        rec_y[:, 0], rec_u[:, 0], rec_r[:, 0] = y, torques(y, r0), r0
        k = 1
        for step in range(n_steps):
            t = t0 + step * self.dt
            info = {}
            target0, target1 = targets_at(t), targets_at(t + self.dt)
            if np.any(slewed):  # the servos' references instead of the targets
                r1, held = dynamics_numpy.slew(ref, target0, target1, speed, self.dt)
                target0 = np.where(slewed, ref, target0)
                target1 = r1
            try:
                with np.errstate(all='raise'):
                    y_new = dynamics_numpy.ros2_step(
                        y, target0, target1, self.P, self.dt, self._pd, info
                    )
            except (FloatingPointError, np.linalg.LinAlgError):
                y_new = np.full_like(y, np.nan)
            broken = ~np.all(np.isfinite(y_new), axis=1) | np.any(
                np.abs(y_new[:, n + 2 : 2 * n + 2]) > dynamics_numba.RATE_LIMIT, axis=1
            )
            if np.any(broken):
                status[broken] = dynamics_numba.NON_FINITE
                fail[broken] = step
                break
            y = y_new
            ref = target1
            if np.any(slewed):
                limited += held
            contacts += self._count_contacts(y, info['pen_end'], info['deep'])
            if (step + 1) % every == 0:
                rec_y[:, k], rec_u[:, k], rec_r[:, k] = y, torques(y, ref), ref
                k += 1
        self.y = np.ascontiguousarray(y)
        self.servo_reference = np.ascontiguousarray(ref)
        return rec_y, rec_u, status, fail, contacts, rec_r, limited

    def _count_contacts(self, y, pen, deep):
        """Update ``touching`` from a step's contacts (``deep``: the deepest penetration it
        found per point) and the penetrations at its end; return the new contacts per fish
        (the numba kernel's rule, see the module doc)."""
        hit = (
            np.zeros(self.touching.shape, dtype=bool)
            if deep is None
            else (deep > 0).any(axis=(2, 3))
        )
        new = (hit & (self.touching == 0)).sum(axis=1)
        free = (
            ~dynamics_numpy.near_walls(y, self.P)[:, None]
            if pen is None
            else (
                (pen.max(axis=(2, 3)) < -CONTACT_RELEASE_M)
                | ~dynamics_numpy.near_walls(y, self.P)[:, None]
            )
        )
        self.touching[free & ~hit] = 0
        self.touching[hit] = 1
        return new


def run_chunked(
    sim,
    times,
    tables,
    duration,
    record_dt,
    progress=None,
    chunk_s=1.0,
    table_index=None,
    raise_on_error=True,
):
    """Run ``sim`` for ``duration`` s in chunks (for progress) and join the trajectories
    (with ``raise_on_error=False``, a fish that went non-finite in any chunk is ``failed``);
    ``chunk_s=None``: in one run, ``progress`` not updated."""
    parts, done = [], 0.0
    kw = dict(record_dt=record_dt, table_index=table_index, raise_on_error=raise_on_error)
    if chunk_s is None:
        return sim.run(times, tables, duration, **kw)
    while done < duration - 1e-12:
        step = min(chunk_s, duration - done)
        part = sim.run(times, tables, step, **kw)
        parts.append(part if not parts else drop_first(part))
        done += step
        if progress:
            progress.update(done)
    if not parts:
        return sim.run(times, tables, 0.0, **kw)
    return join(parts)


def join(parts):
    """One trajectory of consecutive ``parts`` (each after the first without its first
    sample, see :func:`drop_first`); the wall contacts, the steps and the steps at the
    servos' speed limits add up."""
    first = parts[0]
    first.t = np.concatenate([p.t for p in parts])
    first.y = np.concatenate([p.y for p in parts], axis=1)
    first.u = np.concatenate([p.u for p in parts], axis=1)
    first.references = np.concatenate([p.references for p in parts], axis=1)
    first.wall_contacts = np.sum([p.wall_contacts for p in parts], axis=0)
    first.speed_limited_steps = np.sum([p.speed_limited_steps for p in parts], axis=0)
    first.steps = sum(p.steps for p in parts)
    first.failed = np.logical_or.reduce(
        [getattr(p, 'failed', np.zeros(p.y.shape[0], bool)) for p in parts]
    )
    return first


def drop_first(part):
    """``part`` without its first sample (the last of the part before it)."""
    part.t, part.y, part.u = part.t[1:], part.y[:, 1:], part.u[:, 1:]
    part.references = part.references[:, 1:]
    return part
