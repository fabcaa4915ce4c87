"""``twin bench skin``: what it costs to deform the pedestrians' meshes, two ways, in the same run.

* **skin** (what the twin uses): MuJoCo ``<skin>`` bound to the mocap skeleton; posing a pedestrian is
  writing nine mocap poses, and MuJoCo blends the vertices inside ``mjv_updateScene``.
* **vertex update**: each pedestrian a mesh geom whose vertices are skinned in numpy every frame
  (:meth:`twin.scene.human_model.Body.skin`) and sent to the renderer again (``mjr_uploadMesh``).

Both render the same 640×360 frame of three walking pedestrians on the default street; a scene with
the pedestrians hidden is the floor.
"""
from __future__ import annotations

import statistics
import time

import mujoco
import numpy as np
from dm_control import mjcf

from twin.scene.compose import SceneSpec, build_scene
from twin.scene.pedestrian import Motion, PedestrianSpec, random_appearance
from twin.sensors.camera import Camera
from twin.sim import Twin, TwinConfig


def _specs(n: int) -> tuple[PedestrianSpec, ...]:
    rng = np.random.default_rng(0)
    return tuple(PedestrianSpec(Motion(start=(9.0 + 4.0 * k, -3.5 + 1.5 * k), end=(9.0 + 4.0 * k, 20.0), speed_mps=1.4),
                                kind=("adult", "adult", "child")[k % 3], appearance=random_appearance(rng))
                 for k in range(n))


def bench_skin(frames: int = 40, repeats: int = 3, n_pedestrians: int = 3, width_px: int = 640,
               height_px: int = 360) -> dict:
    """Frames per second of the two deformation methods and of the scene without pedestrians."""
    specs = _specs(n_pedestrians)
    twin = Twin(TwinConfig(scene=SceneSpec(pedestrians=specs)))
    twin.reset()
    cam = Camera(twin.model, twin.data, width_px, height_px, twin.pedestrians.geom_owner)
    peds = twin.pedestrians

    # the vertex-update variant: a model of its own with mesh geoms in place of the skins
    root = build_scene(SceneSpec(pedestrians=specs))
    for i in range(n_pedestrians):
        skin = next(sk for sk in root.deformable.skin if sk.name == f"pedestrian_{i}_skin")
        root.asset.add("mesh", name=f"pedestrian_{i}_mesh", vertex=skin.vertex, face=skin.face,
                       texcoord=skin.texcoord, inertia="shell")
        root.worldbody.add("geom", name=f"pedestrian_{i}_meshgeom", type="mesh", mesh=f"pedestrian_{i}_mesh",
                           material=skin.material, contype=0, conaffinity=0, group=5)
        skin.remove()
    physics = mjcf.Physics.from_mjcf_model(root)
    m2, d2 = physics.model.ptr, physics.data.ptr
    mujoco.mj_forward(m2, d2)
    d2.qpos[:] = twin.data.qpos
    mujoco.mj_kinematics(m2, d2)
    r2 = mujoco.Renderer(m2, height=height_px, width=width_px)
    opt = cam.option
    mesh_ids = [m2.mesh(f"pedestrian_{i}_mesh").id for i in range(n_pedestrians)]
    # MuJoCo centres a mesh on its centroid: undo that offset when writing skinned world vertices
    geom_ids = [m2.geom(f"pedestrian_{i}_meshgeom").id for i in range(n_pedestrians)]

    def frame_skin(k: int) -> None:
        peds.update(k / 15.0)
        cam.render_rgb()

    lbs_s, upload_s = [], []

    def frame_vertices(k: int) -> None:
        t_s = k / 15.0
        for i, (mid, gid) in enumerate(zip(mesh_ids, geom_ids)):
            t0 = time.perf_counter()
            v = peds.vertices(i, t_s)
            rot = d2.geom_xmat[gid].reshape(3, 3)
            local = (v - d2.geom_xpos[gid]) @ rot
            adr, n = m2.mesh_vertadr[mid], m2.mesh_vertnum[mid]
            m2.mesh_vert[adr:adr + n] = local
            t1 = time.perf_counter()
            mujoco.mjr_uploadMesh(m2, r2._mjr_context, mid)
            t2 = time.perf_counter()
            lbs_s.append(t1 - t0)
            upload_s.append(t2 - t1)
        r2.update_scene(d2, camera=cam.cam_id, scene_option=opt)
        r2.render()

    def frame_empty(k: int) -> None:
        for i in range(n_pedestrians):
            peds.visible[i] = False
        peds.update(k / 15.0)
        cam.render_rgb()
        for i in range(n_pedestrians):
            peds.visible[i] = True

    runs = {"skin": frame_skin, "vertex_update": frame_vertices, "no_pedestrians": frame_empty}
    times: dict[str, list[float]] = {k: [] for k in runs}
    for f in runs.values():
        f(0)
    for _ in range(repeats):
        for name, f in runs.items():
            t0 = time.perf_counter()
            for k in range(frames):
                f(k)
            times[name].append(time.perf_counter() - t0)
    r2.close()
    cam.close()
    fps = {k: frames / statistics.median(v) for k, v in times.items()}
    return {
        "width_px": width_px, "height_px": height_px, "frames": frames, "repeats": repeats,
        "pedestrians": n_pedestrians, "skin_vertices_each": int(twin.model.skin_vertnum[0]),
        "skin_triangles_each": int(twin.model.skin_facenum[0]),
        "fps": fps, "ms_per_frame": {k: 1000.0 / v for k, v in fps.items()},
        "vertex_update_numpy_skinning_ms_per_pedestrian": 1000.0 * statistics.median(lbs_s),
        "vertex_update_upload_ms_per_pedestrian": 1000.0 * statistics.median(upload_s),
        "pedestrian_cost_ms": {k: 1000.0 / fps[k] - 1000.0 / fps["no_pedestrians"] for k in ("skin", "vertex_update")},
        "chosen": "skin",
        "times_s": times,
        "note": "ms_per_frame includes posing, scene update, render and pixel read-back",
    }
