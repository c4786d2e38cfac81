"""The trainer plant: a discrete MultibodyPlant from the URDF, in the project's joint order.

MultibodyPlant orders the state of each arm as its kinematic chain (yaw, pitch, roll,
translation, grasp) while the project orders joints as the thesis does (pitch, yaw, ...).
:func:`add_trainer_plant` hides that: its ``state`` output and its ``generalized_force`` input
are in project order (permutation gains in C++, no Python per step). The actuators are declared
in project order in the URDF, so ``actuation`` is the plant's own input.

Friction is not part of MultibodyPlant (URDF friction is ignored): the
:class:`~iras_drake.systems.stribeck_friction.StribeckFriction` system feeds it back through the
applied generalized force input, on the velocity sampled at each step of the discrete plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    AddMultibodyPlantSceneGraph,
    DiscreteContactApproximation,
    MultibodyPlant,
)
from pydrake.multibody.tree import BodyIndex, JointActuatorIndex, JointIndex, ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.primitives import Adder, MatrixGain

from iras_drake.config import ConfigError
from iras_drake.conventions import JOINT_NAMES, N_JOINTS, default_urdf, models_dir
from iras_drake.trainer.config import PlantConfig
from iras_drake.trainer.dynamics import PRISMATIC, REVOLUTE, WELD, ChainModel, subtree
from iras_drake.trainer.friction import JointFriction, stable_band


def resolve_urdf(path: str | Path | None) -> Path:
    """The URDF to load: ``path`` or the shipped model; a missing file is a clear error."""
    p = Path(path) if path else default_urdf()
    if not p.is_file():
        raise ConfigError("file does not exist", field="plant.urdf", value=str(p))
    if p.suffix.lower() != ".urdf":
        raise ConfigError("must be a .urdf file", field="plant.urdf", value=str(p))
    return p


def load_trainer_model(plant: MultibodyPlant, urdf: str | Path | None = None) -> None:
    """Parse the trainer URDF into ``plant`` (not finalised)."""
    parser = Parser(plant)
    parser.package_map().Add("iras_drake_models", str(models_dir() / "urdf"))
    path = resolve_urdf(urdf)
    try:
        parser.AddModels(str(path))
    except RuntimeError as exc:  # Drake's parser reports a bad model as RuntimeError
        raise ConfigError(f"cannot be parsed as a URDF: {str(exc).splitlines()[0][:300]}",
                          field="plant.urdf", value=str(path)) from None


def joint_permutation(plant: MultibodyPlant) -> np.ndarray:
    """P (10 x 10) with ``v_project = P @ v_plant`` (also for positions)."""
    p = np.zeros((N_JOINTS, plant.num_velocities()))
    names = {}
    for i in range(plant.num_joints()):
        j = plant.get_joint(JointIndex(i))
        if j.num_velocities() == 1:
            names[j.name()] = j.velocity_start()
    missing = [n for n in JOINT_NAMES if n not in names]
    if missing or plant.num_velocities() != N_JOINTS:
        raise ConfigError(f"plant.urdf: joints {missing} missing or extra joints present; "
                          f"need exactly {list(JOINT_NAMES)}")
    for r, n in enumerate(JOINT_NAMES):
        p[r, names[n]] = 1.0
    return p


def chain_model(plant: MultibodyPlant, permutation) -> ChainModel | None:
    """The finalised ``plant``'s bodies as a :class:`~iras_drake.trainer.dynamics.ChainModel`
    (default parameters, joints in project order by ``permutation``), or None where the compiled
    pass would not be Drake's numbers (Drake's route then serves): a body's inboard joint that is
    not a weld, revolute or prismatic joint, an actuator's reflected (rotor) inertia, which Drake
    adds to the mass matrix, or a model instance with gravity switched off."""
    if any(plant.get_joint_actuator(JointActuatorIndex(i)).default_reflected_inertia() != 0.0
           for i in range(plant.num_actuators())):
        return None
    if not all(plant.gravity_field().is_enabled(ModelInstanceIndex(i))
               for i in range(plant.num_model_instances())):
        return None
    to_project = np.argmax(np.asarray(permutation), axis=0)  # plant velocity index -> project
    world = plant.world_body().index()
    inboard = {}
    for i in range(plant.num_joints()):
        j = plant.get_joint(JointIndex(i))
        inboard[j.child_body().index()] = j
    bodies = [b for b in (plant.get_body(BodyIndex(i)) for i in range(plant.num_bodies()))
              if b.index() != world]
    if any(b.index() not in inboard for b in bodies):
        return None
    order: list = []
    placed = {world}
    while len(order) < len(bodies):  # parents before children
        ready = [b for b in bodies
                 if b.index() not in placed and inboard[b.index()].parent_body().index() in placed]
        if not ready:
            return None
        order.extend(ready)
        placed.update(b.index() for b in ready)
    row = {b.index(): k for k, b in enumerate(order)}
    n = len(order)
    arr = {k: np.zeros(s) for k, s in (("r_pf", (n, 3, 3)), ("p_pf", (n, 3)), ("r_mb", (n, 3, 3)),
                                       ("p_mb", (n, 3)), ("axis", (n, 3)), ("mass", n), ("com", (n, 3)),
                                       ("inertia", (n, 3, 3)))}
    parent, kind, joint = np.full(n, -1, np.int64), np.zeros(n, np.int64), np.full(n, -1, np.int64)
    for k, b in enumerate(order):
        j = inboard[b.index()]
        name = j.type_name()
        if name == "weld":
            kind[k] = WELD
        elif name in ("revolute", "prismatic") and j.num_velocities() == 1:
            kind[k] = REVOLUTE if name == "revolute" else PRISMATIC
            a = np.asarray(j.revolute_axis() if name == "revolute" else j.translation_axis(), float)
            arr["axis"][k] = a / np.linalg.norm(a)
            joint[k] = to_project[j.velocity_start()]
        else:
            return None
        p = j.parent_body().index()
        parent[k] = -1 if p == world else row[p]
        x_pf = j.frame_on_parent().GetFixedPoseInBodyFrame()
        x_mb = j.frame_on_child().GetFixedPoseInBodyFrame().inverse()
        arr["r_pf"][k], arr["p_pf"][k] = x_pf.rotation().matrix(), x_pf.translation()
        arr["r_mb"][k], arr["p_mb"][k] = x_mb.rotation().matrix(), x_mb.translation()
        m_bo = b.default_spatial_inertia()  # about the body's origin, in the body
        mass, c = m_bo.get_mass(), np.asarray(m_bo.get_com(), float)
        arr["mass"][k], arr["com"][k] = mass, c
        # to the centre of mass: I_cm = I_Bo - m (|c|^2 E - c c^T)
        arr["inertia"][k] = (m_bo.CalcRotationalInertia().CopyToFullMatrix3()
                             - mass * (c @ c * np.eye(3) - np.outer(c, c)))
    if sorted(joint[kind != WELD].tolist()) != list(range(plant.num_velocities())):
        return None
    return ChainModel(parent=parent, kind=kind, joint=joint, moves=subtree(parent),
                      gravity=np.asarray(plant.gravity_field().gravity_vector(), float),
                      n_joints=plant.num_velocities(), **arr)


def friction_bands(plant: MultibodyPlant, friction: JointFriction, dt: float, f_des_max: float,
                   perm: np.ndarray) -> np.ndarray:
    """Per-joint sign bands (m/s at the contact) that keep the explicit friction step stable.

    Uses the smallest mass-matrix diagonal over the insertion range (the instrument's centre of
    mass passes near the trocar at full insertion, which makes pitch and yaw lightest there).
    """
    ctx = plant.CreateDefaultContext()
    diag = np.full(N_JOINTS, np.inf)
    for depth in np.linspace(0.0, 0.35, 8):
        q = np.zeros(N_JOINTS)
        q[[3, 8]] = depth
        plant.SetPositions(ctx, perm.T @ q)
        diag = np.minimum(diag, perm @ np.diag(plant.CalcMassMatrix(ctx)))
    force = friction.breakaway_torque(f_des_max) / friction.radius
    return stable_band(force, friction.radius, diag, dt)


@dataclass
class TrainerParts:
    """Handles to the trainer plant in a builder (all ports in project joint order)."""

    plant: MultibodyPlant
    scene_graph: object
    state: OutputPort  # 20: q (rad, m), v (rad/s, m/s)
    actuation: InputPort  # 10: N*m, N
    generalized_force_inputs: list[InputPort]  # each 10: N*m, N, summed into the plant
    permutation: np.ndarray
    urdf: Path
    friction: object | None = None  # StribeckFriction system, if enabled


def add_trainer_plant(builder: DiagramBuilder, cfg: PlantConfig, n_force_inputs: int = 1,
                      name: str = "trainer", live_outputs: bool = False) -> TrainerParts:
    """Add plant, scene graph, friction and the joint-order adapters to ``builder``.

    ``n_force_inputs`` extra generalized-force inputs (project order) are summed with friction
    into the plant's applied generalized force; connect every one of them.

    ``live_outputs``: Drake's live (not sampled) output ports. A sampled plant steps as an
    unrestricted update, which Drake applies before the discrete updates of the same instant,
    so a controller sampling with the plant sees the state the plant has just computed; live,
    the plant steps as a discrete update beside the controller's, which then reads the state of
    one plant step before (at 1 kHz that extra 1 ms of delay raised the 3.4.1 tip error from
    0.10 to 0.13-0.16 mm, and a training loop whose force loop runs at the plant's rate went
    NaN at 0.14 s). Live ports skip the per-step sample (reaction forces, accelerations), about a
    third of the plant's cost at 20 kHz, where the extra delay is 50 us: the multi-rate loop
    uses them, every loop whose controllers sample at the plant's rate does not.
    """
    from iras_drake.systems.stribeck_friction import StribeckFriction

    urdf = resolve_urdf(cfg.urdf)
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, cfg.time_step_s)
    plant.set_name(f"{name}_plant")
    load_trainer_model(plant, urdf)
    # TAMSI: the plant has no contact, and TAMSI steps it about 4x faster than SAP here.
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kTamsi)
    if not cfg.gravity:
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    if live_outputs:
        plant.SetUseSampledOutputPorts(False)
    plant.Finalize()
    perm = joint_permutation(plant)
    big = np.zeros((2 * N_JOINTS, 2 * N_JOINTS))
    big[:N_JOINTS, :N_JOINTS] = perm
    big[N_JOINTS:, N_JOINTS:] = perm
    to_project = builder.AddNamedSystem(f"{name}_state_order", MatrixGain(big))
    builder.Connect(plant.get_state_output_port(), to_project.get_input_port())
    to_plant = builder.AddNamedSystem(f"{name}_force_order", MatrixGain(perm.T))
    builder.Connect(to_plant.get_output_port(), plant.get_applied_generalized_force_input_port())
    n_sum = n_force_inputs + (1 if cfg.friction.enabled else 0)
    inputs: list[InputPort] = []
    friction = None
    if n_sum == 0:
        from pydrake.systems.primitives import ConstantVectorSource

        zero = builder.AddNamedSystem(f"{name}_no_force", ConstantVectorSource(np.zeros(N_JOINTS)))
        builder.Connect(zero.get_output_port(), to_plant.get_input_port())
    else:
        adder = builder.AddNamedSystem(f"{name}_force_sum", Adder(n_sum, N_JOINTS))
        builder.Connect(adder.get_output_port(), to_plant.get_input_port())
        inputs = [adder.get_input_port(i) for i in range(n_sum)]
        if cfg.friction.enabled:
            law = JointFriction(cfg.friction.per_arm())
            law.bands = friction_bands(plant, law, cfg.time_step_s, cfg.friction.f_des_max_n, perm)
            friction = builder.AddNamedSystem("friction", StribeckFriction(law))
            builder.Connect(to_project.get_output_port(), friction.get_input_port(0))
            builder.Connect(friction.get_output_port(0), inputs.pop())
    return TrainerParts(plant, scene_graph, to_project.get_output_port(),
                        plant.get_actuation_input_port(), inputs, perm, urdf, friction)
