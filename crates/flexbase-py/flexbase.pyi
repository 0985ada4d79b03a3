"""Cartesian compliance control of a robot arm on an elastic base (Ott, Albu-Schäffer,
Hirzinger, IROS 2006): models, scenarios, the controller and the closed-loop simulator.

Units are SI throughout (m, kg, s, rad, N, N·m). The first ``base_dof`` DoF of a model are
the unmeasured elastic base deflection x_b, the rest the arm angles θ. Vectors are 1-D
``float64`` numpy arrays (any 1-D array-like is accepted as input), matrices 2-D arrays.

Errors: bad input raises ``ValueError`` with the library's message (naming the key path,
input or file); a file that cannot be read raises ``FileNotFoundError``/``OSError``; a run
that fails numerically raises :class:`RunError`.
"""

from os import PathLike
from typing import Any, Dict, List, Literal, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

#: The arm's initial posture θ₀ of the paper's study (rad).
PAPER_INITIAL_POSTURE: List[float]
#: Built-in model names (``"paper"``).
BUILTIN_MODELS: List[str]
#: Built-in scenario names (``"paper"`` = ``"paper_sim1"``, ``"paper_sim2"``).
BUILTIN_SCENARIOS: List[str]

Vector = npt.NDArray[np.float64]
Matrix = npt.NDArray[np.float64]
ArrayLike = Union[npt.ArrayLike, Sequence[float]]
StrPath = Union[str, "PathLike[str]"]
Variant = Literal["proposed", "reference", "ideal"]

class RunError(RuntimeError):
    """A simulation or control step failed numerically (non-finite state or torque,
    singular mass matrix); the message is the library's and names the time."""

class Model:
    """An immutable model: joints (the first ``base_dof`` are the elastic base x_b, the
    rest the arm θ), masses and inertias, gravity, base stiffness K_b and damping D_b,
    named frames."""

    @staticmethod
    def builtin(name: str) -> Model:
        """A built-in model (``"paper"``: the paper's reconstructed planar system)."""
    @staticmethod
    def from_toml(text: str, overlay: Optional[str] = None) -> Model:
        """A model from the text of a flexbase TOML model file, with an optional overlay
        text. Raises ValueError naming the key path."""
    @staticmethod
    def from_urdf(text: str, overlay: Optional[str] = None) -> Model:
        """A model from URDF text, completed by an optional TOML overlay text (gravity,
        the elastic base joints with K_b and D_b, the tool frame, extra frames)."""
    @staticmethod
    def load(model: StrPath, overlay: Optional[StrPath] = None) -> Model:
        """A built-in name, a ``.toml`` model file or a ``.urdf`` file, with an optional
        overlay file (the CLI's MODEL and ``--overlay``)."""
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int:
        """Number of DoF (base + arm)."""
    @property
    def base_dof(self) -> int:
        """Number of elastic base DoF m."""
    @property
    def arm_dof(self) -> int:
        """Number of actuated arm DoF n."""
    @property
    def joint_names(self) -> List[str]:
        """Joint names in DoF order (base first)."""
    @property
    def frame_names(self) -> List[str]: ...
    @property
    def tool_frame(self) -> Optional[str]: ...
    @property
    def gravity(self) -> Vector:
        """Gravity (m/s², world frame), shape (3,)."""
    @property
    def base_stiffness(self) -> Matrix:
        """K_b (N/m, N·m/rad), shape (m, m)."""
    @property
    def base_damping(self) -> Matrix:
        """D_b (N·s/m, N·m·s/rad), shape (m, m)."""
    @property
    def total_mass(self) -> float:
        """Total mass (kg)."""
    def frame_pose(self, q: ArrayLike, frame: Optional[str] = None) -> Tuple[Vector, Matrix]:
        """Position (3,) (m) and rotation (3, 3) of ``frame`` (default: the tool frame) in
        world axes at configuration ``q`` (all DoF, base first; rad, m)."""
    def gravity_torques(self, q: ArrayLike) -> Vector:
        """g(q) = (∂V_g/∂q)ᵀ (N·m, N), shape (dof,)."""
    def mass_matrix(self, q: ArrayLike) -> Matrix:
        """M(q), shape (dof, dof)."""

class Scenario:
    """A validated scenario: plant, controller, initial state, simulation settings and the
    target and wrench signals. A value: methods return new scenarios."""

    @staticmethod
    def builtin(name: str) -> Scenario:
        """``"paper"`` (= ``"paper_sim1"``), ``"paper_sim1"`` or ``"paper_sim2"``."""
    @staticmethod
    def from_toml(text: str, base_dir: Optional[StrPath] = None) -> Scenario:
        """A scenario from TOML text; model files and ``from_scenario`` paths in it are
        relative to ``base_dir``. Raises ValueError naming the key path."""
    @staticmethod
    def load(scenario: StrPath) -> Scenario:
        """A built-in name or a ``.toml`` scenario file (the CLI's SCENARIO)."""
    def replace(
        self,
        *,
        variant: Optional[Variant] = None,
        iterations: Optional[int] = None,
        tolerance: Optional[float] = None,
        max_iterations: Optional[int] = None,
        warm_start: Optional[bool] = None,
        duration: Optional[float] = None,
        step: Optional[float] = None,
        control: Optional[Literal["continuous", "sampled"]] = None,
        control_rate: Optional[float] = None,
        integrator: Optional[Literal["rk4", "semi_implicit_euler"]] = None,
        record_every: Optional[int] = None,
        energy_audit: Optional[bool] = None,
        q0: Optional[ArrayLike] = None,
        q_dot0: Optional[ArrayLike] = None,
    ) -> Scenario:
        """A copy with a changed controller (variant, N or tolerance (√J) with a cap,
        warm start), simulation (duration s, step s, control mode, control rate Hz,
        integrator, record_every, energy audit) or initial state (all DoF, base first;
        giving ``q0`` or ``q_dot0`` drops ``from_scenario``)."""
    def resolved(self) -> Scenario:
        """A copy whose initial state is the final state of ``from_scenario`` (simulated
        now)."""
    @property
    def name(self) -> str: ...
    @property
    def description(self) -> str: ...
    @property
    def plant(self) -> Model:
        """The plant's model (with ``[plant]`` overrides)."""
    @property
    def controller_model(self) -> Model:
        """The controller's nominal model (with ``[controller.model]`` overrides)."""
    @property
    def q0(self) -> Vector:
        """Initial configuration (all DoF, base first; rad, m)."""
    @property
    def q_dot0(self) -> Vector:
        """Initial velocity (rad/s, m/s)."""
    @property
    def from_scenario(self) -> Optional[str]: ...
    @property
    def variant(self) -> Variant: ...
    @property
    def iterations(self) -> int:
        """N (the cap in tolerance mode)."""
    @property
    def tolerance(self) -> Optional[float]:
        """The estimate tolerance (√J) in tolerance mode."""
    @property
    def task(self) -> Literal["planar", "pose", "position"]: ...
    @property
    def duration(self) -> float:
        """Simulated duration (s)."""
    @property
    def step(self) -> float:
        """Integrator step (s)."""
    @property
    def control(self) -> Literal["continuous", "sampled"]: ...
    @property
    def control_rate(self) -> Optional[float]:
        """Control rate (Hz) when sampled."""
    @property
    def integrator(self) -> Literal["rk4", "semi_implicit_euler"]: ...
    @property
    def wrench_frame(self) -> str: ...
    def target(self, t: float) -> Tuple[Vector, Vector]:
        """Target f₀(t) in task coordinates (planar: x m, y m, angle rad) and its rate, at
        time ``t`` (s)."""
    def wrench(self, t: float) -> Tuple[Vector, Vector]:
        """External wrench at ``wrench_frame`` in world axes, force (N) then moment (N·m),
        shape (6,), and its rate, at time ``t`` (s)."""

class Diagnostics:
    """The base estimate's diagnostics of one control step."""

    @property
    def iterations(self) -> int:
        """Iterations used N (0 for reference and ideal)."""
    @property
    def converged(self) -> bool:
        """The a-posteriori error bound is within the tolerance."""
    @property
    def residual(self) -> float:
        """Fixed-point residual ‖T(x̄) − x̄‖_K (√J)."""
    @property
    def last_step(self) -> float:
        """‖x⁽ᴺ⁾ − x⁽ᴺ⁻¹⁾‖_K (√J)."""
    @property
    def contraction_estimate(self) -> Optional[float]:
        """Ratio of the last two steps ≈ the contraction factor ρ (None for N < 1)."""
    @property
    def error_bound(self) -> Optional[float]:
        """A-posteriori bound on ‖x̄ − x_exact‖_K (√J)."""
    @property
    def status(
        self,
    ) -> Literal["converged", "iteration_limit", "not_contracting", "non_finite", "not_estimated"]: ...
    @property
    def singular_jacobian(self) -> bool: ...
    @property
    def jacobian_margin(self) -> float:
        """Smallest Cholesky pivot of J_m J_mᵀ over its largest diagonal entry."""

class StepResult:
    """The output of one control step (arrays are fresh copies on each access)."""

    @property
    def tau(self) -> Vector:
        """Commanded torques τ = τ_g + τ_c + τ_d (n,) (N·m, N)."""
    @property
    def tau_gravity(self) -> Vector:
        """Gravity compensation g_m(x̄, θ) (n,) (N·m, N)."""
    @property
    def tau_stiffness(self) -> Vector:
        """−(∂V_c/∂θ)ᵀ(x̄, θ) (n,) (N·m, N)."""
    @property
    def tau_damping(self) -> Vector:
        """−J_mᵀ D_d J_m θ̇ (n,) (N·m, N)."""
    @property
    def base_estimate(self) -> Vector:
        """The base deflection the law used (m,) (rad, m): x̄_b, zeros (reference) or the
        given true x_b (ideal)."""
    @property
    def base_next(self) -> Vector:
        """One more iterate T(x̄) (m,) (rad, m)."""
    @property
    def task_error(self) -> Vector:
        """e(x̄, θ) at the estimate (planar: e_x m, e_y m, e_angle rad)."""
    @property
    def potential_v0(self) -> float:
        """V_0(x̄, θ) (J)."""
    @property
    def task_potential(self) -> float:
        """V_c(x̄, θ) (J)."""
    @property
    def saturated(self) -> bool:
        """A torque or torque-rate limit of the scenario's controller changed τ (then
        ``tau`` is saturated and the three parts sum to the unsaturated command)."""
    @property
    def torque_limited(self) -> npt.NDArray[np.bool_]:
        """Per arm joint: the magnitude limit was active."""
    @property
    def rate_limited(self) -> npt.NDArray[np.bool_]:
        """Per arm joint: the rate limit was active."""
    @property
    def diagnostics(self) -> Diagnostics: ...
    @property
    def variant(self) -> Variant: ...
    def to_dict(self) -> Dict[str, Any]:
        """The keys of ``flexbase torque ... --json``."""

class RealtimeStep:
    """One real-time cycle: the torque to send and what the step did."""

    @property
    def tau(self) -> Vector:
        """The command to send (n,) (N·m, N) in the torque-output convention, after the
        limits; never NaN."""
    @property
    def ok(self) -> bool: ...
    @property
    def error(self) -> Optional[str]: ...
    @property
    def error_kind(self) -> Optional[str]: ...
    @property
    def fault_action(
        self,
    ) -> Literal[
        "none", "hold", "ramp_to_gravity", "gravity", "zero", "recovering",
        "target_rejected", "rate_from_position",
    ]: ...
    @property
    def fault_cycles(self) -> int: ...
    @property
    def overrun(self) -> bool: ...
    @property
    def status(self) -> str: ...
    @property
    def iterations(self) -> int: ...
    @property
    def converged(self) -> bool: ...
    @property
    def saturated(self) -> bool: ...
    @property
    def fallback_weight(self) -> float: ...
    @property
    def in_fallback(self) -> bool: ...
    @property
    def blending(self) -> bool: ...
    @property
    def target_near_half_turn(self) -> bool: ...
    @property
    def target_normalised(self) -> bool: ...
    def to_dict(self) -> Dict[str, Any]: ...

class Controller:
    """The compliance controller of Ott et al. (2006): estimates x̄_b(θ) with N
    iterations of the contraction (8) from 0 and commands
    τ = g_m(x̄, θ) − (∂V_c/∂θ)ᵀ(x̄, θ) − J_mᵀ D_d J_m θ̇ (N·m, N)."""

    def __init__(
        self,
        scenario: Union[Scenario, StrPath, None] = None,
        *,
        variant: Optional[Variant] = None,
        iterations: Optional[int] = None,
        tolerance: Optional[float] = None,
        max_iterations: Optional[int] = None,
        warm_start: Optional[bool] = None,
        torque_output: Optional[Literal["total", "without_fixed_base_gravity"]] = None,
        fault_policy: Optional[Literal["hold_then_gravity", "zero"]] = None,
        torque_rate_limits: Optional[Sequence[float]] = None,
        torque_limits: Optional[Sequence[float]] = None,
        control_period: Optional[float] = None,
    ) -> None:
        """The controller of ``scenario`` (a Scenario, a built-in name or a ``.toml``
        path; default ``"paper"``) with optional overrides. The real-time ones:
        ``torque_output`` (``without_fixed_base_gravity`` for libfranka, whose firmware
        adds the fixed-base gravity), ``fault_policy``, ``torque_rate_limits`` (N·m/s per
        joint, per command of ``control_period`` s, as libfranka's limiter),
        ``torque_limits`` (N·m)."""
    def step_realtime(
        self,
        dt: float,
        theta: ArrayLike,
        theta_dot: Optional[ArrayLike] = None,
        target: Optional[ArrayLike] = None,
        base_deflection: Optional[ArrayLike] = None,
        *,
        fixed_base_gravity: Optional[ArrayLike] = None,
    ) -> RealtimeStep:
        """One real-time cycle (the library's ``step_into``): faults graded by what is
        valid (a bad target keeps the stored one; a bad θ̇ runs the law on θ̇ differenced
        from θ; a bad θ runs the fault policy), every command rate-limited as sent.
        Never raises for a bad sample; ``RealtimeStep.error`` says what was wrong."""
    def step_without_sample(self, dt: float) -> RealtimeStep:
        """A cycle without a fresh sample: the fault policy's command."""
    def activate(self, theta: ArrayLike, previous_command: Optional[ArrayLike] = None) -> None:
        """Take over the arm at θ: reset, store the target at rest (when none is stored),
        seed the fault policy, take ``previous_command`` (default zeros) as the last one
        sent."""
    def set_target(self, target: ArrayLike, blend_time: float = 0.0) -> None:
        """The stored target, blended over ``blend_time`` s."""
    def set_target_at_rest(self, theta: ArrayLike) -> None:
        """Store the target that holds the arm where it is at rest at θ."""
    @property
    def stored_target(self) -> Optional[Vector]:
        """The stored target, or None."""
    def set_task_stiffness(self, stiffness: ArrayLike, blend_time: float = 0.0) -> None:
        """K_d (r×r, SPD), blended over ``blend_time`` s."""
    def set_task_damping(self, damping: ArrayLike, blend_time: float = 0.0) -> None:
        """D_d (r×r, symmetric PSD), blended over ``blend_time`` s."""
    @property
    def torque_output(self) -> Literal["total", "without_fixed_base_gravity"]:
        """The convention of ``step_realtime``'s torque."""
    def last_output(self) -> StepResult:
        """The last step's full output."""
    def step(
        self,
        theta: ArrayLike,
        theta_dot: Optional[ArrayLike] = None,
        target: Optional[ArrayLike] = None,
        base_deflection: Optional[ArrayLike] = None,
    ) -> StepResult:
        """One control step: arm angles θ (n,) (rad, m), rates θ̇ (rad/s, m/s; default
        zeros), target in task coordinates (default ``default_target``), the true base
        deflection (rad, m; ideal variant only). ValueError for a wrong length or a
        non-finite input; RunError for a non-finite torque."""
    def torque(
        self,
        theta: ArrayLike,
        theta_dot: Optional[ArrayLike] = None,
        target: Optional[ArrayLike] = None,
        base_deflection: Optional[ArrayLike] = None,
    ) -> Vector:
        """``step(...).tau`` without the result object (N·m, N)."""
    def benchmark_step(
        self,
        n: int,
        theta: ArrayLike,
        theta_dot: Optional[ArrayLike] = None,
        target: Optional[ArrayLike] = None,
        base_deflection: Optional[ArrayLike] = None,
        *,
        warmup: Optional[int] = None,
    ) -> float:
        """Mean wall time (s) of one Rust control step over ``n`` steps in a Rust loop
        (after ``warmup`` steps, default n // 10 + 1), GIL released."""
    def target_at(self, theta: ArrayLike) -> Vector:
        """The target with zero task error at θ with x_b = 0."""
    def task_error_at(
        self, theta: ArrayLike, base_deflection: ArrayLike, target: Optional[ArrayLike] = None
    ) -> Vector:
        """e(x_b, θ) at a given base deflection, e.g. the plant's true x_b (the true tool
        error; ``StepResult.task_error`` is at the estimate)."""
    def reset(self) -> None:
        """Forget the warm-start state, the rate limit's previous command and the fault
        history; finish blends at their goals."""
    @property
    def base_pass(self) -> Literal["direct_3d", "rigid_arm_3d", "planar", "planar_rigid_arm"]:
        """The evaluation strategy (default the fastest that applies; the torques agree
        to rounding). Settable; ValueError when unknown or not applicable."""
    @base_pass.setter
    def base_pass(
        self, name: Literal["direct_3d", "rigid_arm_3d", "planar", "planar_rigid_arm"]
    ) -> None: ...
    @property
    def applicable_passes(self) -> List[str]:
        """The evaluation strategies that apply to this model and task."""
    def set_target_rate(
        self, rate: ArrayLike, acceleration: Optional[ArrayLike] = None
    ) -> None:
        """How the target moves, for a scenario with ``feedforward = "velocity"`` or
        ``"acceleration"``: the first and second time derivatives of the target
        coordinates (target_len values each; pose: m/s, then the quaternion's derivative,
        1/s; default zeros), held until set again (docs/tracking.md)."""
    @property
    def feedforward(self) -> Literal["none", "velocity", "acceleration"]:
        """The moving target's feed-forward."""
    @property
    def nullspace_projection(
        self,
    ) -> Optional[Literal["unprojected", "static", "dynamically_consistent"]]:
        """How the null-space term reaches the joints (docs/nullspace.md); None without
        one. Settable by name (not blended: switch at rest); ValueError when unknown or
        when the controller has no null-space term."""
    @nullspace_projection.setter
    def nullspace_projection(
        self, name: Literal["unprojected", "static", "dynamically_consistent"]
    ) -> None: ...
    @property
    def variant(self) -> Variant: ...
    @property
    def iterations(self) -> int: ...
    @property
    def tolerance(self) -> Optional[float]: ...
    @property
    def warm_start(self) -> bool: ...
    @property
    def model(self) -> Model: ...
    @property
    def task(self) -> Literal["planar", "pose", "position"]: ...
    @property
    def frame(self) -> str: ...
    @property
    def target_len(self) -> int: ...
    @property
    def default_target(self) -> Vector: ...
    @property
    def stiffness(self) -> Matrix:
        """K_d, shape (r, r) (planar: N/m, N/m, N·m/rad)."""
    @property
    def damping(self) -> Matrix:
        """D_d, shape (r, r) (planar: N·s/m, N·s/m, N·m·s/rad)."""

def load_model(model: StrPath, overlay: Optional[StrPath] = None) -> Model:
    """``Model.load``."""

def load_scenario(scenario: StrPath) -> Scenario:
    """``Scenario.load``."""

def simulate(scenario: Union[Scenario, StrPath], name: Optional[str] = None) -> Dict[str, Any]:
    """Simulate (resolving ``from_scenario`` first). Returns ``{"trace": {column: array},
    "units": {column: unit}, "summary": {...}, "q_final": array, "q_dot_final": array}``;
    the summary is the CLI's ``summary.json`` ``runs[]`` object (``e_t`` m, ``e_r`` rad,
    ``x_b``, ``x_b_estimate``, ``energy_residual_max`` J, ...)."""

def check(
    scenario: Union[Scenario, StrPath], samples: int = 300, base_box: float = 0.05
) -> Dict[str, Any]:
    """Assumptions 1 and 2 (α_g, α_c), the local contraction factor and stability
    condition: the keys of ``flexbase check --json`` plus ``ok``."""

def identify_base(
    model: Model,
    log: str,
    measure: Optional[str] = None,
    structure: str = "full",
    fix: Sequence[str] = (),
    offsets: Sequence[str] = (),
    noise: Sequence[float] = (1e-4,),
    rotation_noise: float = 1e-4,
    tracker_offset: bool = False,
) -> Dict[str, Any]:
    """The base stiffness K_b from a static log (CSV text, docs/identify.md), as
    ``flexbase identify fit``: ``measure`` ``"base"`` (measured deflection) or ``"tool"``
    (tool poses); returns the keys of ``identify.json`` (``stiffness`` N/m, N·m/rad,
    ``parameters`` with ``value``, ``std``, ``lower_95``, ``upper_95``, ``covariance``,
    ...). Raises ``ValueError`` for bad data (too few postures, NaN cells, undetermined
    directions, a K_b that is not positive definite)."""

def identify_decay(
    model: Model,
    log: str,
    stiffness: Optional[np.ndarray] = None,
    structure: str = "full",
    fix: Sequence[str] = (),
    noise: Sequence[float] = (1e-4,),
    fit_stiffness: bool = True,
) -> Dict[str, Any]:
    """The base damping D_b from a ring-down log (CSV text: ``time [s]``, ``base_<joint>``
    columns in m and rad at a uniform step, the posture's ``theta_<joint>``), as
    ``flexbase identify fit --decay``; ``stiffness`` the K_b (m×m, N/m, N·m/rad) of the
    linearised base, default the model's (also refitted from the ring-down as a check
    unless ``fit_stiffness=False``). Returns ``damping`` (N·s/m, N·m·s/rad),
    ``stiffness``, ``estimates``, ``equilibrium``, ``modes`` (``frequency_hz``,
    ``damping_ratio``), ``reduced_chi2``, ``residual_rms``, ``iterations``, ``measured``,
    ``predicted``. Raises ``ValueError`` for bad data."""

def sweep(
    scenario: StrPath,
    *,
    out: StrPath,
    set: Sequence[str] = (),
    sample: Sequence[str] = (),
    samples: Optional[int] = None,
    seed: int = 1,
    shard: Union[str, Tuple[int, int], None] = None,
    threads: Optional[int] = None,
    force: bool = False,
) -> Dict[str, Any]:
    """``flexbase sweep SCENARIO --set … --sample … --samples N --seed S --shard i/n --out
    DIR --threads T``: the same files, byte for byte (the CLI's own code), the same flag
    semantics and messages.

    ``set``: ``"KEY=V1,V2,…"`` per grid key, in the key's unit (e.g.
    ``"plant.base_stiffness_scale=0.8,1,1.2"``, dimensionless; ``"simulation.duration=5"``,
    s); the grid is their Cartesian product, the first key slowest. ``sample``:
    ``"KEY=normal(μ, σ)"``, ``"KEY=uniform(a, b)"`` or ``"KEY=lognormal(μ, σ)"`` (μ, σ of
    ln X) in the key's unit; needs ``samples`` (platforms per grid point; sample s draws
    from a generator seeded by (``seed``, s)). ``shard``: run slice i of n (0-based) into
    ``out/shard-i-of-n`` (default: the Slurm array's task when ``SLURM_ARRAY_TASK_ID`` and
    ``SLURM_ARRAY_TASK_COUNT`` are set, else the whole study). ``threads``: worker threads
    (default the CPUs). ``force``: write into a non-empty directory without flexbase
    output. ``scenario`` (a built-in name or a ``.toml`` path) is recorded in
    ``sweep.json`` as given: give every shard, and any run to compare with, the same string.

    The GIL is released during the run. Nothing is printed on stdout (the CLI's lines are
    off); on stderr, progress bars only when it is a terminal, and the CLI's notes (a
    previous run's outputs in ``out`` replaced; a controller K_b that differs from an
    ``identify(...)`` fit's K̂).

    Calls may run concurrently (threads, Ray tasks) into different directories; two
    calls of one process into the same ``out`` (not a shard's subdirectory) would share
    its staging directory, which is named by the process id.

    Returns ``{"dir": str, "sweep": dict, "study": dict | None}``: the directory written
    and its parsed ``sweep.json`` and ``study.json`` (a whole sampled study only; e_t
    percentiles in m, e_r in rad). Raises ``ValueError`` for bad input and
    ``RunError`` when runs failed (the files are written), with the CLI's message.
    """

def sweep_merge(dirs: Sequence[StrPath], out: StrPath, force: bool = False) -> Dict[str, Any]:
    """``flexbase sweep merge DIR… --out OUT``: joins shard directories (any order) into
    the files the unsharded run writes, byte for byte, summary and figures included.
    Returns the dict ``sweep`` returns, for ``out``. Raises ``ValueError`` (the CLI's
    message) for a directory that is not a shard, a duplicate or missing shard, shards of
    another study, an unfinished shard."""
