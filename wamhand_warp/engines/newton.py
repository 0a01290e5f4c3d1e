"""Newton engine behind the seam: builds N worlds of the case-study scene and steps them.

Everything Newton-specific lives here. After each :meth:`NewtonEngine.step` the engine fills
:attr:`NewtonEngine.signals` (:class:`~wamhand_warp.engines.signals.EngineSignals`); the rest of the code sees
nothing else. Its inputs are the arrays bound with :meth:`NewtonEngine.bind`
(:class:`~wamhand_warp.engines.base.EngineInputs`: the servo torques and the handle wrench, both read at
every step). The interface is :class:`~wamhand_warp.engines.base.Engine`.

Solver (measured on this scene, see README "Engine choice"): Newton's MuJoCo family. One world on
the CPU ("mujoco_cpu") runs MuJoCo C through ``SolverMuJoCo(use_mujoco_cpu=True)``; batches, and any
CUDA device, run mujoco_warp ("mujoco_warp"). :meth:`NewtonEngine.compiled_scene` gives the compiled
one-world model that :mod:`wamhand_warp.engines.mujoco_c` steps (the CPU default). Both integrate the same MuJoCo model (implicit-fast Euler, elliptic friction cones,
Newton solver), so a variant gives the same physics alone and in a batch, up to float32 vs float64.

Per-world parameters (object mass, the three friction keys, table height) are Newton model arrays changed in place
with ``notify_model_changed``: a sweep over them needs no rebuild and no kernel recompile.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from wamhand_warp.model import robot
from wamhand_warp.model.scene import InitialConfiguration, SceneCfg, SimCfg, initial_configuration, scene_mjcf
from wamhand_warp.engines.base import (
    CONTACT_GAP, FRICTION_PARAMS, ROLE_ENV, ROLE_HAND, ROLE_OBJECT, ROLE_OTHER, WORLD_PARAMS, CompiledScene,
    EngineInputs, apply_solver_options, check_world_param, object_inertial,
)
from wamhand_warp.engines.signals import MAX_CONTACTS, EngineSignals
from wamhand_warp.spatial import matrix_to_quat


class NewtonEngine:
    """N worlds of WAM + BH8-280 + object + table in one Newton model, stepped together."""

    def __init__(self, scene: SceneCfg, sim: SimCfg, *, compile_only: bool = False):
        """``compile_only``: build and compile the model (and the index tables) only, no stepping
        state (what :meth:`compiled_scene` needs)."""
        import newton

        self.scene_cfg = scene
        self.sim_cfg = sim
        self.world_count = sim.world_count
        self.device = wp.get_device(sim.device)
        self.dt = float(sim.dt)
        self.solver_name = sim.resolved_solver()
        self.init: InitialConfiguration = initial_configuration(scene)

        world = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(world)
        # Contacts are generated within 2 mm only: Newton's 0.1 m default floods the solver with rows.
        world.rigid_gap = CONTACT_GAP
        world.add_mjcf(scene_mjcf(scene), enable_self_collisions=True)
        builder = newton.ModelBuilder()
        newton.solvers.SolverMuJoCo.register_custom_attributes(builder)
        builder.replicate(world, self.world_count)
        self.model = builder.finalize(device=self.device)
        self.model.gravity.assign(np.tile(np.array([[0.0, 0.0, -9.81]], dtype=np.float32), (self.model.gravity.shape[0], 1)))
        self._build_index_tables(world)
        self._set_initial_state()

        use_cpu = self.solver_name in ("mujoco_cpu", "mujoco_c")
        self.solver = newton.solvers.SolverMuJoCo(
            self.model,
            use_mujoco_cpu=use_cpu,
            integrator="implicitfast",
            cone="elliptic",
            solver="newton",
            iterations=sim.iterations,
            ls_iterations=sim.ls_iterations,
            impratio=float(sim.impratio),
            nconmax=48,
            njmax=220,
            disable_contacts=False,
        )
        # MuJoCo's soft friction lets a held object creep (1-2 deg/s with noslip off); its no-slip
        # post-solver removes that (SimCfg.noslip_iterations / noslip_tolerance, see SimCfg). Newton
        # exposes no argument for it, so it is set on the compiled MuJoCo / mujoco_warp model.
        if use_cpu:
            apply_solver_options(self.solver.mj_model.opt, sim)
        else:
            apply_solver_options(self.solver.mjw_model.opt, sim)
        if compile_only:
            return
        self.state_0 = self.model.state()
        self.state_1 = self.model.state()
        self.control = self.model.control()
        newton.eval_fk(self.model, self.model.joint_q, self.model.joint_qd, self.state_0)
        self.collision = newton.CollisionPipeline(self.model, rigid_contact_max=self.solver.get_max_contact_count())
        self.contacts = self.collision.contacts()
        kinds = {self.solver.ObservableKind.CONTACT_F, self.solver.ObservableKind.BODY_PARENT_F}
        self.observables = self.solver.observables(kinds=kinds, contacts=self.contacts)

        self.signals = EngineSignals.allocate(self.world_count, self.device)
        self.sensor_in_palm = wp.transform_identity()
        #: Inputs read at every step (bind others with :meth:`bind`): servo torques (W, 15) [arm 7, hand 8]
        #: from :class:`~wamhand_warp.devices.servos.JointServos`, handle wrench (W, 6) on the object.
        self.inputs = EngineInputs(wp.zeros((self.world_count, 15), dtype=wp.float32, device=self.device),
                                   wp.zeros((self.world_count, 6), dtype=wp.float32, device=self.device))
        self.steps = 0
        self._gather()

    # ------------------------------------------------------------------------------------------
    # construction
    # ------------------------------------------------------------------------------------------
    def _build_index_tables(self, world) -> None:
        import newton

        m = self.model
        labels = list(m.joint_label)
        q_start = m.joint_q_start.numpy()
        qd_start = m.joint_qd_start.numpy()
        jworld = m.joint_world.numpy()
        body_labels = list(m.body_label)
        bworld = m.body_world.numpy()
        wc = self.world_count

        def joint_tables(names):
            qi = np.zeros((wc, len(names)), dtype=np.int32)
            di = np.zeros((wc, len(names)), dtype=np.int32)
            for k, name in enumerate(names):
                found = [j for j, lab in enumerate(labels) if lab.split("/")[-1] == name]
                for j in found:
                    qi[jworld[j], k] = q_start[j]
                    di[jworld[j], k] = qd_start[j]
                if len(found) != wc:
                    raise RuntimeError(f"joint {name}: found {len(found)} copies, expected {wc}")
            return qi, di

        arm_names = [f"wam_j{i + 1}" for i in range(robot.ARM_DOF_COUNT)]
        self._arm_qi, self._arm_di = joint_tables(arm_names)
        self._hand_qi, self._hand_di = joint_tables(list(robot.HAND_JOINT_NAMES))
        self._obj_qi, self._obj_di = joint_tables(["object_free"])

        def body_table(name):
            out = np.zeros(wc, dtype=np.int32)
            found = [b for b, lab in enumerate(body_labels) if lab.split("/")[-1] == name]
            if len(found) != wc:
                raise RuntimeError(f"body {name}: found {len(found)} copies, expected {wc}")
            for b in found:
                out[bworld[b]] = b
            return out

        self._palm_body = body_table("bh_palm")
        names = []
        for lab in body_labels:
            leaf = lab.split("/")[-1]
            if leaf not in names:
                names.append(leaf)
        #: MJCF names of the bodies of one world, and their Newton body index per world (world_count, B).
        self.body_names = tuple(names)
        self._world_bodies = np.stack([body_table(n) for n in names], axis=1)
        self._object_body = body_table("object")
        pads = np.stack([body_table(f"bh_f{k}_outer") for k in (1, 2, 3)] + [self._palm_body], axis=1)
        self._pad_body = pads.astype(np.int32)

        shape_labels = list(m.shape_label)
        shape_body = m.shape_body.numpy()
        role = np.full(m.shape_count, ROLE_OTHER, dtype=np.int32)
        hand_bodies = set()
        for k in (1, 2, 3):
            for part in ("knuckle", "inner", "outer"):
                hand_bodies.add(f"bh_f{k}_{part}")
        hand_bodies.add("bh_palm")
        self._table_shape = np.zeros(wc, dtype=np.int32)
        sworld = m.shape_world.numpy()
        for s, lab in enumerate(shape_labels):
            leaf = lab.split("/")[-1]
            b = shape_body[s]
            bname = body_labels[b].split("/")[-1] if b >= 0 else ""
            if leaf.endswith("_pad_col"):
                role[s] = int(leaf[1]) - 1
            elif leaf == "palm_col":
                role[s] = 3
            elif bname in hand_bodies:
                role[s] = ROLE_HAND
            elif bname == "object":
                role[s] = ROLE_OBJECT
            if leaf in ("table", "floor"):
                role[s] = ROLE_ENV
            if leaf == "table":
                self._table_shape[sworld[s]] = s
        self._shape_role = role
        #: Collision shapes (a body's visual shapes have a role too, but no contact).
        self._collides = (m.shape_flags.numpy() & int(newton.ShapeFlags.COLLIDE_SHAPES)) != 0
        d = self.device
        self.arm_q_index = wp.array(self._arm_qi, dtype=wp.int32, device=d)
        self.arm_qd_index = wp.array(self._arm_di, dtype=wp.int32, device=d)
        self.hand_q_index = wp.array(self._hand_qi, dtype=wp.int32, device=d)
        self.hand_qd_index = wp.array(self._hand_di, dtype=wp.int32, device=d)
        self.pad_body = wp.array(self._pad_body, dtype=wp.int32, device=d)
        self.palm_body = wp.array(self._palm_body, dtype=wp.int32, device=d)
        self.object_body = wp.array(self._object_body, dtype=wp.int32, device=d)
        self.shape_role = wp.array(role, dtype=wp.int32, device=d)
        self.shape_world = wp.array(np.maximum(sworld, 0).astype(np.int32), dtype=wp.int32, device=d)
        self.shape_body = wp.array(shape_body.astype(np.int32), dtype=wp.int32, device=d)

    def _set_initial_state(self, arm_q: np.ndarray | None = None, object_pose: np.ndarray | None = None) -> None:
        q = self.model.joint_q.numpy()
        for w in range(self.world_count):
            q[self._arm_qi[w]] = self.init.arm_q if arm_q is None else arm_q[w]
            q[self._hand_qi[w]] = self.init.hand_q
            o = self.init.object_pose if object_pose is None else object_pose[w]
            quat = matrix_to_quat(o[:3, :3])
            q[self._obj_qi[w, 0] : self._obj_qi[w, 0] + 7] = np.concatenate([o[:3, 3], quat])
        self.model.joint_q.assign(q)
        self.model.joint_qd.zero_()
        self._joint_q0 = q.copy()

    def reset(self, arm_q: np.ndarray | None = None, object_pose: np.ndarray | None = None) -> None:
        """Put every world back at t = 0; optionally with per-world arm joints ``arm_q`` ``(world_count, 7)``
        and object poses ``object_pose`` ``(world_count, 4, 4)`` (the hand keeps its initial joints; the
        servos hold the new pose)."""
        import newton

        if arm_q is not None:
            arm_q = np.asarray(arm_q, dtype=np.float64)
            if arm_q.shape != (self.world_count, robot.ARM_DOF_COUNT):
                raise ValueError(f"arm_q: expected shape ({self.world_count}, 7), got {arm_q.shape}")
        if object_pose is not None:
            object_pose = np.asarray(object_pose, dtype=np.float64)
            if object_pose.shape != (self.world_count, 4, 4):
                raise ValueError(f"object_pose: expected shape ({self.world_count}, 4, 4), got {object_pose.shape}")
        self._set_initial_state(arm_q, object_pose)
        self.solver.reset(self.state_0)
        wp.copy(self.state_0.joint_q, self.model.joint_q)
        self.state_0.joint_qd.zero_()
        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0)
        self.signals.time.zero_()
        self.steps = 0
        self.inputs.handle_wrench.zero_()
        self.inputs.servo_torque.zero_()
        self._gather()

    def compiled_scene(self) -> CompiledScene:
        """World 0 of this engine's model as MuJoCo compiles it, with the seam's MuJoCo indices (needs
        a MuJoCo C solver: "mujoco_cpu" or ``compile_only``)."""
        m = self.solver.mj_model
        body_map = self.solver.mjc_body_to_newton.numpy().reshape(-1)[: m.nbody]
        to_mj_body = {int(b): i for i, b in enumerate(body_map) if b >= 0}
        geom_map = self.solver.mjc_geom_to_newton_shape.numpy().reshape(-1)[: m.ngeom]
        geom_role = np.where(geom_map >= 0, self._shape_role[np.maximum(geom_map, 0)], -1).astype(np.int32)
        jnt_map = self.solver.mjc_jnt_to_newton_jnt.numpy().reshape(-1)[: m.njnt]
        newton_q_start = self.model.joint_q_start.numpy()
        q_to_mj = {int(newton_q_start[jnt_map[j]]): (int(m.jnt_qposadr[j]), int(m.jnt_dofadr[j])) for j in range(m.njnt)}
        table_geom = [g for g in range(m.ngeom) if int(geom_map[g]) == int(self._table_shape[0])]
        obj = q_to_mj[int(self._obj_qi[0, 0])]
        return CompiledScene(
            mj_model=m, init=self.init, body_names=self.body_names,
            arm_qpos=np.array([q_to_mj[int(i)][0] for i in self._arm_qi[0]]),
            arm_dof=np.array([q_to_mj[int(i)][1] for i in self._arm_qi[0]]),
            hand_qpos=np.array([q_to_mj[int(i)][0] for i in self._hand_qi[0]]),
            hand_dof=np.array([q_to_mj[int(i)][1] for i in self._hand_qi[0]]),
            obj_qpos=obj[0], obj_dof=obj[1],
            palm_body=to_mj_body[int(self._palm_body[0])], obj_body=to_mj_body[int(self._object_body[0])],
            pad_bodies=np.array([to_mj_body[int(b)] for b in self._pad_body[0]]),
            bodies=np.array([to_mj_body.get(int(b), -1) for b in self._world_bodies[0]]),
            geom_role=geom_role, table_geom=table_geom[0] if table_geom else -1,
        )  # fmt: skip

    def body_poses(self) -> np.ndarray:
        """World poses (world_count, B, 7) [p, q xyzw] of the bodies in :attr:`body_names` (a host copy,
        for recording; not used in the control loop)."""
        return self.state_0.body_q.numpy()[self._world_bodies].copy()

    # ------------------------------------------------------------------------------------------
    # per-world parameters
    # ------------------------------------------------------------------------------------------
    def set_world_param(self, name: str, values) -> None:
        """Set a per-world physical parameter (one value per world) without rebuilding the model.

        Raises:
            ValueError: unknown name, wrong length, or a value out of range.
        """
        from newton import ModelFlags

        values = check_world_param(name, values, self.world_count)
        if name == "object_mass":
            # the object's own mass properties at that body mass (handle kept), as a fresh build gives them
            mass = self.model.body_mass.numpy()
            com = self.model.body_com.numpy()
            inertia = self.model.body_inertia.numpy()
            for w in range(self.world_count):
                b = self._object_body[w]
                mass[b], com[b], inertia[b] = object_inertial(self.scene_cfg, values[w])
            self._object_mass = values.astype(np.float32).astype(np.float64)
            self.model.body_mass.assign(mass)
            self.model.body_com.assign(com)
            self.model.body_inv_mass.assign(np.where(mass > 0, 1.0 / np.maximum(mass, 1e-12), 0.0))
            self.model.body_inertia.assign(inertia)
            inv = np.array([np.linalg.inv(i) if np.abs(np.linalg.det(i)) > 0 else np.zeros((3, 3)) for i in inertia])
            self.model.body_inv_inertia.assign(inv)
            self.solver.notify_model_changed(ModelFlags.BODY_INERTIAL_PROPERTIES)
        elif name in FRICTION_PARAMS:
            # the key's shapes (by seam role) get the triplet the MJCF build writes (pads: + torsion)
            from wamhand_warp.model.contact_model import FRICTION_KEYS, friction_values

            mu = self.model.shape_material_mu.numpy()
            mu_t = self.model.shape_material_mu_torsional.numpy()
            sworld = self.model.shape_world.numpy()
            for s in np.nonzero(np.isin(self._shape_role, FRICTION_KEYS[name]) & self._collides)[0]:
                mu[s], mu_t[s], _ = friction_values(name, values[sworld[s]])
            self.model.shape_material_mu.assign(mu)
            self.model.shape_material_mu_torsional.assign(mu_t)
            self.solver.notify_model_changed(ModelFlags.SHAPE_PROPERTIES)
        elif name == "table_height":
            xf = self.model.shape_transform.numpy()
            half = 0.5 * self.scene_cfg.table_size[2]
            for w in range(self.world_count):
                xf[self._table_shape[w], 2] = values[w] - half
            self.model.shape_transform.assign(xf)
            self.solver.notify_model_changed(ModelFlags.SHAPE_PROPERTIES)

    def get_world_param(self, name: str) -> np.ndarray:
        """(world_count,) current values of a per-world physical parameter."""
        if name == "object_mass":  # the body's mass (SceneCfg.object_mass), without the handle
            if not hasattr(self, "_object_mass"):
                from wamhand_warp.model.object_shape import body_mass

                return np.full(self.world_count, float(np.float32(body_mass(self.scene_cfg))))
            return self._object_mass.copy()
        if name in FRICTION_PARAMS:
            from wamhand_warp.model.contact_model import FRICTION_KEYS

            mu = self.model.shape_material_mu.numpy()
            sworld = self.model.shape_world.numpy()
            sel = np.nonzero(np.isin(self._shape_role, FRICTION_KEYS[name]) & self._collides)[0]
            out = np.zeros(self.world_count)
            out[sworld[sel]] = mu[sel]
            return out
        if name == "table_height":
            xf = self.model.shape_transform.numpy()
            return xf[self._table_shape, 2].astype(np.float64) + 0.5 * self.scene_cfg.table_size[2]
        raise ValueError(f"world parameter: expected one of {', '.join(WORLD_PARAMS)}, got {name!r}")

    # ------------------------------------------------------------------------------------------
    # stepping
    # ------------------------------------------------------------------------------------------
    def bind(self, inputs: EngineInputs) -> None:
        """Read the servo torques (world_count, 15) and the handle wrench (world_count, 6) from these
        arrays at every step."""
        for name, arr, cols in (("servo_torque", inputs.servo_torque, 15), ("handle_wrench", inputs.handle_wrench, 6)):
            if arr.shape != (self.world_count, cols):
                raise ValueError(f"{name}: expected ({self.world_count}, {cols}), got {arr.shape}")
        self.inputs = inputs

    def step(self) -> int:
        """Advance every world by one time step ``dt`` and refresh :attr:`signals`; returns 0 (a
        diverged world shows as a non-finite object pose in the signals)."""
        from wamhand_warp.kernels import servo

        wp.launch(servo.scatter_joint_torque_kernel, dim=(self.world_count, 15),
                  inputs=[self.arm_qd_index, self.hand_qd_index, self.inputs.servo_torque], outputs=[self.control.joint_f],
                  device=self.device)  # fmt: skip
        self.state_0.clear_forces()
        from wamhand_warp.kernels import engine_io

        wp.launch(engine_io.apply_object_wrench_kernel, dim=self.world_count,
                  inputs=[self.object_body, self.inputs.handle_wrench], outputs=[self.state_0.body_f], device=self.device)  # fmt: skip
        self.solver.step(self.state_0, self.state_1, self.control, self.contacts, self.dt, observables=self.observables)
        self.state_0, self.state_1 = self.state_1, self.state_0
        self.steps += 1
        self._gather()
        return 0

    def close(self) -> None:
        """Nothing to release (for the engine interface)."""

    def _gather(self) -> None:
        from wamhand_warp.kernels import engine_io as k

        s = self.signals
        wp.launch(
            k.gather_joint_signals_kernel,
            dim=self.world_count,
            inputs=[
                self.arm_q_index, self.arm_qd_index, self.hand_q_index, self.hand_qd_index,
                self.pad_body, self.palm_body, self.object_body,
                self.state_0.joint_q, self.state_0.joint_qd, self.state_0.body_q, self.state_0.body_qd,
                self.model.body_com, self.observables.body_parent_f, self.sensor_in_palm,
                self.dt if self.steps > 0 else 0.0,
            ],
            outputs=[s.time, s.arm_q, s.arm_qd, s.hand_q, s.hand_qd, s.pad_pose, s.wrist_wrench,
                     s.sensor_pose, s.palm_pose, s.object_pose, s.object_twist],
            device=self.device,
        )  # fmt: skip
        wp.launch(k.clear_contact_slots_kernel, dim=(self.world_count, MAX_CONTACTS),
                  inputs=[s.contact_count, s.contact_pad, s.contact_force_n, s.env_force], device=self.device)  # fmt: skip
        c = self.contacts
        wp.launch(
            k.gather_hand_contacts_kernel,
            dim=c.rigid_contact_max,
            inputs=[self.shape_role, self.shape_world, self.shape_body, c.rigid_contact_count,
                    c.rigid_contact_shape0, c.rigid_contact_shape1, c.rigid_contact_point0, c.rigid_contact_point1,
                    c.rigid_contact_normal, self.observables.contact_f, self.state_0.body_q],
            outputs=[s.contact_count, s.contact_pad, s.contact_point, s.contact_normal, s.contact_force_n,
                     s.contact_force_t, s.env_force],
            device=self.device,
        )  # fmt: skip
        wp.launch(k.finish_contact_slots_kernel, dim=(self.world_count, MAX_CONTACTS),
                  inputs=[s.contact_count, s.contact_pad, s.contact_point, s.contact_normal, s.contact_force_t],
                  device=self.device)  # fmt: skip
