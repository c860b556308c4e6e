"""Parameters of the N-link hydrodynamic fish (section III) and their derived constants.

Conventions (see the docs' model page, docs/model.md, which fixes the paper's typos):

* The model numbers its links **tail first**: link 0 is the tail fin, link n-1 the head, and
  every link angle theta_i points forwards (from the link's rear end to its front end).
  The joint between model links i and i+1 has the angle phi_i = theta_i - theta_(i+1)
  (phi = D theta): the counter-clockwise rotation of the link behind relative to the link
  ahead, which is the wire's joint angle of :mod:`fish_msgs_py.contract`. Only the order
  differs: :func:`wire_to_model_joints` and :func:`model_to_wire_joints` are the one place
  the mapping is written.
* l_i is the **half** length (the link is 2 l_i long); J_i = m_i l_i^2 / 3.
* Parameters are given head first, as in the paper's section IV-D.
* The tank's walls (:class:`Walls`) are part of the model: x = 0 and x = tank_length_m,
  y = 0 and y = tank_width_m of the ``tank`` frame (origin at a corner, x along the long side).
* The joints' servos (:class:`Servos`: a speed limit, a torque limit and a deadband per joint)
  are part of the model too; by default they are off, and the joints are the paper's PD.
"""

import math
from dataclasses import dataclass, field, fields, replace

import numpy as np

from fish_dynamics_sim.errors import ModelError, OfflineError
from fish_msgs_py.robot import PROTOTYPE

# The prototype's body, from its robot file (fish_msgs_py/data/robots/prototype.yaml)
PROTOTYPE_LENGTHS_M = PROTOTYPE.lengths_m
PROTOTYPE_MASSES_KG = PROTOTYPE.masses_kg
PROTOTYPE_HEIGHT_SEMI_AXIS_M = PROTOTYPE.height_m  # a: normal to the swimming plane
PROTOTYPE_WIDTH_SEMI_AXIS_M = PROTOTYPE.width_m  # b: in-plane width

#: Normal stiffness of a wall contact, N/m per contact point: a whole prototype (0.85 kg)
#: on one point at 0.5 m/s would sink 2 mm into the wall undamped (0.5 sqrt(0.85 / k));
#: measured with the damping, 1.3 mm (benchmarks/bench_walls.py).
WALL_STIFFNESS_N_M = 5.0e4
#: Normal damping of a wall contact, N s/m per point (damping ratio 0.24 for the whole
#: prototype on one point, 0.5 for its head alone: a wet, mostly inelastic knock).
WALL_DAMPING_N_S_M = 100.0
#: Coulomb friction coefficient along a wall (wet fish skin on glass or acrylic).
WALL_FRICTION = 0.2
#: Slip speed of the regularised friction, m/s: below it friction falls linearly to zero.
WALL_SLIP_M_S = 0.01
#: Depth over which a contact's stiffness and damping fade in, m: the force and its
#: stiffness are continuous in the penetration (and the integrator's step in the state).
WALL_EPS_M = 1.0e-4


def _tuple(values):
    return tuple(float(v) for v in np.atleast_1d(np.asarray(values, dtype=float)))


@dataclass(frozen=True)
class Body:
    """Per-link geometry and mass, head first.

    Attributes:
        lengths_m: full link lengths, m.
        masses_kg: link masses, kg.
        height_m: a, the ellipse semi-axis normal to the swimming plane, m.
        width_m: b, the in-plane semi-axis, m.
    """

    lengths_m: tuple = PROTOTYPE_LENGTHS_M
    masses_kg: tuple = PROTOTYPE_MASSES_KG
    height_m: tuple = PROTOTYPE_HEIGHT_SEMI_AXIS_M
    width_m: tuple = PROTOTYPE_WIDTH_SEMI_AXIS_M

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _tuple(getattr(self, f.name)))
        n = len(self.lengths_m)
        if n < 2:
            raise ModelError(f'a fish needs at least 2 links; received {n}')
        for f in fields(self):
            values = getattr(self, f.name)
            if len(values) != n:
                raise ModelError(f'{f.name} has {len(values)} values for {n} links')
            if not all(np.isfinite(values)) or min(values) <= 0:
                raise ModelError(f'{f.name} must be finite and > 0, received {values}')

    @property
    def n_links(self):
        return len(self.lengths_m)

    @classmethod
    def from_robot(cls, robot):
        """The body of a :class:`fish_msgs_py.robot.Robot`."""
        return cls(robot.lengths_m, robot.masses_kg, robot.height_m, robot.width_m)


@dataclass(frozen=True)
class Fluid:
    """Fluid coefficients (eqs. 35, 40-42) and a constant, irrotational current.

    Attributes:
        C_f: tangential drag coefficient. C_D: normal drag coefficient.
        C_M: added inertia coefficient (fluid torque). C_A: normal added-mass coefficient.
        rho: density, kg/m^3. current_m_s: (V_x, V_y) in ``tank``, m/s.
    """

    C_f: float = 0.03
    C_D: float = 0.2
    C_M: float = 1.0
    C_A: float = 0.0
    rho: float = 1000.0
    current_m_s: tuple = (0.0, 0.0)

    def __post_init__(self):
        for name in ('C_f', 'C_D', 'C_M', 'C_A', 'rho'):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value < 0:
                raise ModelError(f'{name} must be finite and >= 0, received {value}')
            object.__setattr__(self, name, value)
        current = _tuple(self.current_m_s)
        if len(current) != 2 or not all(np.isfinite(current)):
            raise ModelError(f'current_m_s must be two finite numbers, received {current}')
        object.__setattr__(self, 'current_m_s', current)


@dataclass(frozen=True)
class JointControl:
    """PD joint control (eq. 47): u = K_p (alpha* - alpha) - K_d alpha'.

    Gains are scalars (all joints) or one per joint, head to tail. Units N m/rad and
    N m s/rad.
    """

    K_p: object = 100.0
    K_d: object = 0.1

    def gains(self, n_joints):
        out = []
        for name in ('K_p', 'K_d'):
            g = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n_joints,))
            if not np.all(np.isfinite(g)) or np.any(g < 0):
                raise ModelError(f'{name} must be finite and >= 0, received {g}')
            out.append(model_order(g))
        return out


@dataclass(frozen=True)
class Walls:
    """The tank's four walls as a hard boundary for every link (a penalty contact).

    Each link is a capsule for the walls: its midline segment (both end points) with its
    in-plane half-width ``Body.width_m`` (b) as skin, so the body's surface meets the wall.
    At an end point whose skin reaches beyond a wall by the penetration delta > 0 (delta' its
    rate), the wall pushes along its inward normal with f_n = max(0, k (delta - eps/2) +
    c delta') (it never pulls; over the first eps of penetration the spring and the damper
    fade in: k delta^2 / (2 eps) + c (delta / eps) delta') and rubs along itself with
    f_t = -mu f_n v_t / sqrt(v_t^2 + v_s^2) (v_t the tangential speed of the surface point;
    |f_t| < mu f_n), both acting at the surface point.

    Attributes:
        walls: False for open water (the model without walls, exactly).
        tank_length_m, tank_width_m: the tank's inside extent along x and y, m.
        wall_stiffness_N_m: k, per contact point. wall_damping_N_s_m: c, per point.
        wall_friction: mu (at most 1). wall_slip_m_s: v_s, the regularisation of friction.
        wall_eps_m: eps, the depth over which a contact fades in.
    """

    walls: bool = True
    tank_length_m: float = PROTOTYPE.tank.length_m
    tank_width_m: float = PROTOTYPE.tank.width_m
    wall_stiffness_N_m: float = WALL_STIFFNESS_N_M
    wall_damping_N_s_m: float = WALL_DAMPING_N_S_M
    wall_friction: float = WALL_FRICTION
    wall_slip_m_s: float = WALL_SLIP_M_S
    wall_eps_m: float = WALL_EPS_M

    def describe(self):
        """``'1.2 x 0.8 m'``, or ``'off'`` for open water."""
        return f'{self.tank_length_m:g} x {self.tank_width_m:g} m' if self.walls else 'off'

    def __post_init__(self):
        walls = self.walls
        if (
            isinstance(walls, (int, float, np.integer, np.floating))
            and not isinstance(walls, bool)
            and walls in (0, 1)
        ):
            walls = bool(walls)
        if not isinstance(walls, (bool, np.bool_)):
            raise ModelError(f'walls must be true or false (1 or 0), received {walls!r}')
        object.__setattr__(self, 'walls', bool(walls))
        for name, low in (
            ('tank_length_m', 0.0),
            ('tank_width_m', 0.0),
            ('wall_stiffness_N_m', 0.0),
            ('wall_damping_N_s_m', None),
            ('wall_friction', None),
            ('wall_slip_m_s', 0.0),
            ('wall_eps_m', 0.0),
        ):
            value = float(getattr(self, name))
            if not np.isfinite(value) or (value <= low if low is not None else value < 0):
                raise ModelError(
                    f'{name} must be finite and {">" if low is not None else ">="}'
                    f' 0, received {value}'
                )
            object.__setattr__(self, name, value)
        if self.wall_friction > 1:
            raise ModelError(
                f'wall_friction must be <= 1 (a friction that strong can jam a '
                f'link against a wall), received {self.wall_friction}'
            )

    @classmethod
    def from_robot(cls, robot, walls=True):
        """The walls of a :class:`fish_msgs_py.robot.Robot`'s tank."""
        return cls(walls, robot.tank.length_m, robot.tank.width_m)


@dataclass(frozen=True)
class Servos:
    """The joints' servos: what a hobby servo adds to the PD joint of eq. 47.

    Per joint, with alpha* the joint target (from the targets' series), alpha the joint angle:

    * **speed limit** v (``max_speed_rad_s``): the servo's commanded position r (the
      reference the PD acts on) follows alpha* at most at v: r' = v sgn(alpha* - r) while
      r != alpha*, and r = alpha* while alpha* moves slower than v. A sinusoid alpha* = A sin
      (omega t) faster than the servo (A omega > v) becomes a wave of lower amplitude, a
      triangle of amplitude pi v / (2 omega) once v < 0.537 A omega.
    * **deadband** d (``deadband_rad``): the error e = r - alpha gives no torque inside +-d
      and is shrunk by d outside it: e_d = e - clip(e, -d, d) (continuous in e).
    * **torque limit** u_max (``max_torque_N_m``): u = clip(K_p e_d - K_d alpha', -u_max, u_max).

    Each is a scalar (every joint) or one value per joint, head to tail (joint_1 first).
    0 turns a limit off (and so does inf for the speed and the torque); all off (the
    default) is the paper's PD, bit for bit.

    Attributes:
        max_speed_rad_s: v, rad/s (a hobby servo's 0.1 s per 60 degrees is 10.5 rad/s).
        max_torque_N_m: u_max, N m.
        deadband_rad: d, rad.
    """

    max_speed_rad_s: object = 0.0
    max_torque_N_m: object = 0.0
    deadband_rad: object = 0.0

    def __post_init__(self):
        for f in fields(self):
            raw = getattr(self, f.name)
            try:
                values = np.atleast_1d(np.asarray(raw, dtype=float))
            except (TypeError, ValueError):
                raise ModelError(
                    f'{f.name} must be a number or one number per joint, received {raw!r}'
                ) from None
            finite_only = f.name == 'deadband_rad'
            bad = np.isnan(values) | (values < 0) | (finite_only & np.isinf(values))
            if values.ndim != 1 or values.size == 0 or np.any(bad):
                limits = 'finite and >= 0' if finite_only else '>= 0 (0 or inf: off)'
                raise ModelError(
                    f'{f.name} must be {limits}, per joint or one for all; received {raw!r}'
                )
            object.__setattr__(
                self,
                f.name,
                float(values[0]) if np.ndim(raw) == 0 else tuple(float(v) for v in values),
            )

    @property
    def on(self):
        """True when any limit of any joint is on."""
        return any(np.any(np.asarray(getattr(self, f.name)) > 0) for f in fields(self))

    def limits(self, n_joints):
        """(speed, torque, band) per joint in model order: v and u_max with inf for off,
        d with 0 for off."""
        out = []
        for f in fields(self):
            values = np.asarray(getattr(self, f.name), dtype=float)
            if values.ndim == 1 and values.size not in (1, n_joints):
                raise ModelError(
                    f'{f.name} has {values.size} values for {n_joints} joints: '
                    'give one for all joints or one per joint, head to tail'
                )
            values = np.broadcast_to(values.reshape(-1), (n_joints,)).copy()
            if f.name != 'deadband_rad':
                values[values == 0] = math.inf
            out.append(model_order(values))
        return out

    def describe(self):
        """A line for logs and diagnostics: the limits that are on, or 'off'."""
        parts = []
        for f, unit in zip(fields(self), ('rad/s', 'N m', 'rad'), strict=True):
            values = np.atleast_1d(np.asarray(getattr(self, f.name), dtype=float))
            if np.any((values > 0) & np.isfinite(values)):
                text = ', '.join(f'{v:g}' for v in values)
                parts.append(f'{f.name} {text} {unit}')
        return '; '.join(parts) or 'off'


def model_order(head_first):
    """Per-link (or per-joint) values from head-first order to the model's tail-first order."""
    return np.asarray(head_first, dtype=float)[..., ::-1].copy()


def wire_to_model_joints(alpha_wire):
    """Joint angles from the wire's joint_1..joint_n (head to tail) to model order.

    The sign is the same on both sides (see the module doc); only the order flips.
    """
    return model_order(alpha_wire)


def model_to_wire_joints(phi_model):
    """Joint values (angles, rates, torques) from model order to joint_1..joint_n."""
    return model_order(phi_model)


@dataclass(frozen=True)
class FishModel:
    """A fish: body, fluid and control, with every derived constant in model order.

    Derived arrays (tail first): ``l`` half lengths, ``m``, ``J``, ``c_t``, ``c_n``, ``mu_n``,
    ``lambda1..3``, ``K_p``, ``K_d``; matrices ``D`` ((n-1) x n), ``Kt`` = Q A L (positions:
    X = -Kt cos(theta) + e p_x) and ``G`` = Kt^T M Kt (the link-inertia coupling); for the
    walls ``skin`` (the in-plane half-widths b), ``tank`` (length, width), ``wall_reach`` (no
    surface point is farther than this from the CM, m; the simulator skips the walls while
    the CM is farther than it from all four) and ``walls_on``, ``wall_k``, ``wall_c``,
    ``wall_mu``, ``wall_v_slip``; for the servos ``servo_speed`` (v, inf: off),
    ``servo_torque`` (u_max, inf: off), ``servo_band`` (d) per joint.
    """

    body: Body = field(default_factory=Body)
    fluid: Fluid = field(default_factory=Fluid)
    control: JointControl = field(default_factory=JointControl)
    walls: Walls = field(default_factory=Walls)
    servos: Servos = field(default_factory=Servos)

    def __post_init__(self):
        n = self.body.n_links
        fl = self.fluid
        half = model_order(self.body.lengths_m) / 2.0  # l: half lengths
        m = model_order(self.body.masses_kg)
        a = model_order(self.body.height_m)
        b = model_order(self.body.width_m)
        rho, pi = fl.rho, np.pi
        derived = {
            'n': n,
            'l': half,
            'm': m,
            'm_total': float(m.sum()),
            'J': m * half * half / 3.0,
            'c_t': 0.5 * rho * pi * fl.C_f * (a + b) / 2.0 * 2.0 * half,
            'c_n': 0.5 * rho * fl.C_D * 2.0 * a * 2.0 * half,
            'mu_n': rho * pi * fl.C_A * a * a * 2.0 * half,
            'lambda1': rho * pi * fl.C_M * (a * a - b * b) ** 2 * half**3 / 12.0,
            'lambda2': rho * pi * fl.C_f * (a + b) * half**3 / 6.0,
            'lambda3': rho * pi * fl.C_f * (a + b) * half**4 / 8.0,
            'current': np.array(fl.current_m_s),
        }
        D = np.zeros((n - 1, n))
        A = np.zeros((n - 1, n))
        for i in range(n - 1):
            D[i, i], D[i, i + 1] = 1.0, -1.0
            A[i, i], A[i, i + 1] = 1.0, 1.0
        T = np.vstack([D, m / m.sum()])
        Q = np.linalg.inv(T)[:, : n - 1]  # D Q = I, m^T Q = 0
        Kt = Q @ A @ np.diag(half)
        derived.update(D=D, A=A, Q=Q, Kt=Kt, G=Kt.T @ np.diag(m) @ Kt)
        K_p, K_d = self.control.gains(n - 1)
        derived.update(K_p=K_p, K_d=K_d)
        w = self.walls
        derived.update(
            skin=b,
            tank=np.array([w.tank_length_m, w.tank_width_m]),
            wall_reach=float(np.max(np.abs(Kt).sum(axis=1) + half + b)),
            walls_on=1.0 if w.walls else 0.0,
            wall_k=w.wall_stiffness_N_m,
            wall_c=w.wall_damping_N_s_m,
            wall_mu=w.wall_friction,
            wall_v_slip=w.wall_slip_m_s,
            wall_eps=w.wall_eps_m,
        )
        speed, torque, band = self.servos.limits(n - 1)
        derived.update(servo_speed=speed, servo_torque=torque, servo_band=band)
        for key, value in derived.items():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
            object.__setattr__(self, key, value)

    @property
    def n_joints(self):
        return self.n - 1

    def link_positions(self, theta, p):
        """Link CM positions X, Y (model order) from link angles and the CM ``p``."""
        theta = np.asarray(theta, dtype=float)
        X = -(np.cos(theta) @ self.Kt.T) + np.asarray(p)[..., :1]
        Y = -(np.sin(theta) @ self.Kt.T) + np.asarray(p)[..., 1:2]
        return X, Y

    def link_velocities(self, theta, dtheta, dp):
        """Link CM velocities X', Y' (model order)."""
        s, c = np.sin(theta), np.cos(theta)
        dX = (s * dtheta) @ self.Kt.T + np.asarray(dp)[..., :1]
        dY = -(c * dtheta) @ self.Kt.T + np.asarray(dp)[..., 1:2]
        return dX, dY

    def link_ends(self, theta, p):
        """End points of every link (model order): (X, Y) each (..., n, 2), [..., 0] the rear
        end, [..., 1] the front end."""
        theta = np.asarray(theta, dtype=float)
        X, Y = self.link_positions(theta, p)
        side = np.array([-1.0, 1.0])
        ex = X[..., None] + side * (self.l * np.cos(theta))[..., None]
        ey = Y[..., None] + side * (self.l * np.sin(theta))[..., None]
        return ex, ey

    def wall_clearance(self, theta, p):
        """(..., n) the gap between each link's surface (its capsule: the midline with the
        half-width b as skin) and the nearest wall, m; negative: into the wall."""
        ex, ey = self.link_ends(theta, p)
        L, W = self.tank
        gap = np.minimum(np.minimum(ex, L - ex), np.minimum(ey, W - ey)).min(axis=-1)
        return gap - self.skin

    def with_changes(self, **changes):
        """A copy with some body/fluid/control/walls/servos fields changed, by field name."""
        groups = {'body': {}, 'fluid': {}, 'control': {}, 'walls': {}, 'servos': {}}
        for key, value in changes.items():
            for group in groups:
                if key in {f.name for f in fields(getattr(self, group))}:
                    groups[group][key] = value
                    break
            else:
                raise ModelError(f'unknown model parameter {key!r}; known: {model_fields()}')
        import dataclasses

        return FishModel(*(dataclasses.replace(getattr(self, g), **groups[g]) for g in groups))


def model_fields():
    """Names of every body, fluid, control, walls and servos parameter."""
    return [f.name for cls in (Body, Fluid, JointControl, Walls, Servos) for f in fields(cls)]


# --- a model from named settings (`--set`, `--vary`, fish fit) -----------------------------

#: Scalar model parameters that `--set` and `--vary` accept, with their meaning.
MODEL_PARAMETERS = {
    'C_f': 'tangential drag coefficient',
    'C_D': 'normal drag coefficient',
    'C_M': 'added inertia coefficient',
    'C_A': 'normal added-mass coefficient',
    'rho': 'water density, kg/m^3',
    'K_p': 'PD stiffness, N m/rad (all joints)',
    'K_d': 'PD damping, N m s/rad (all joints)',
    'current_x': 'current along tank x, m/s',
    'current_y': 'current along tank y, m/s',
    'walls': "1 or true: the tank's walls stop the fish (default); 0 or false: open water",
    'tank_length': "the walls' extent along tank x, m (default: the robot's tank)",
    'tank_width': "the walls' extent along tank y, m (default: the robot's tank)",
    'servo_max_speed_rad_s': "every joint's servo speed limit, rad/s (0: off, the default; "
    'a hobby servo at 0.1 s per 60 degrees: 10.5)',
    'servo_max_torque_N_m': "every joint's servo torque limit, N m (0: off, the default)",
    'servo_deadband_rad': "every joint's servo deadband, rad (0: off, the default)",
}
#: Per-link body values that `--set FIELD.LINK=VALUE` (e.g. mass_kg.tail) and `fish fit
#: --free` take in place of the robot file's: the link's mass and its ellipse semi-axes.
#: (Lengths stay the robot file's: they shape the gait's joint targets too.)
BODY_FIELDS = ('mass_kg', 'height_m', 'width_m')
#: The servo parameters of `--set` and `--vary`: name -> field of model.Servos.
SERVO_PARAMETERS = {
    'servo_max_speed_rad_s': 'max_speed_rad_s',
    'servo_max_torque_N_m': 'max_torque_N_m',
    'servo_deadband_rad': 'deadband_rad',
}


def body_setting(name):
    """(field, link) of a per-link body setting such as ``mass_kg.tail``, else None."""
    field, dot, link = name.partition('.')
    return (field, link) if dot and field in BODY_FIELDS else None


def apply_body_settings(settings, robot=None):
    """``robot`` (default: the prototype) with the per-link ``FIELD.LINK`` values of
    ``settings`` in place of its own (the other settings are ignored)."""
    robot = robot or PROTOTYPE
    changes = {}
    for name, value in settings.items():
        key = body_setting(name)
        if key is None:
            continue
        field, link = key
        names = [item.name for item in robot.links]
        if link not in names:
            raise OfflineError(
                f'{name}: the robot {robot.name!r} has no link {link!r}; its '
                f'links: {", ".join(names)}'
            )
        value = float(value)
        if not (math.isfinite(value) and value > 0):
            raise OfflineError(f'{name} must be finite and > 0, received {value:g}')
        changes.setdefault(link, {})[field] = value
    if not changes:
        return robot
    links = tuple(replace(item, **changes.get(item.name, {})) for item in robot.links)
    return replace(robot, links=links)


def build_model(settings=None, robot=None):
    """A :class:`FishModel` of ``robot`` (default: the prototype) with scalar parameters from
    ``settings`` (name -> value), and per-link body values named ``FIELD.LINK``
    (:data:`BODY_FIELDS`, e.g. ``mass_kg.tail``) in place of the robot's."""
    settings = dict(settings or {})
    unknown = sorted(k for k in set(settings) - set(MODEL_PARAMETERS) if not body_setting(k))
    if unknown:
        raise OfflineError(
            f'unknown model parameter(s) {unknown}; known: '
            f'{", ".join(MODEL_PARAMETERS)}, and per link '
            f'{", ".join(f + ".LINK" for f in BODY_FIELDS)} (e.g. mass_kg.tail)'
        )
    if any(body_setting(k) for k in settings):
        robot = apply_body_settings(settings, robot)
        settings = {k: v for k, v in settings.items() if not body_setting(k)}
    current = (settings.pop('current_x', 0.0), settings.pop('current_y', 0.0))
    fluid_keys = {'C_f', 'C_D', 'C_M', 'C_A', 'rho'}
    tank = Walls() if robot is None else Walls.from_robot(robot)
    try:
        return FishModel(
            Body.from_robot(robot) if robot is not None else Body(),
            Fluid(current_m_s=current, **{k: v for k, v in settings.items() if k in fluid_keys}),
            JointControl(**{k: v for k, v in settings.items() if k in ('K_p', 'K_d')}),
            Walls(
                settings.get('walls', True),
                settings.get('tank_length', tank.tank_length_m),
                settings.get('tank_width', tank.tank_width_m),
            ),
            _servos(settings),
        )
    except ModelError as exc:
        raise OfflineError(str(exc)) from None


def _servos(settings):
    """The Servos of the ``servo_*`` settings; an error names the setting as it was given."""
    try:
        return Servos(
            **{attr: settings[name] for name, attr in SERVO_PARAMETERS.items() if name in settings}
        )
    except ModelError as exc:
        text = str(exc)
        for name, attr in SERVO_PARAMETERS.items():
            text = text.replace(attr, name)
        raise ModelError(text) from None
