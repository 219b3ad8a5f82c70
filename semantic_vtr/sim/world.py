"""The rendered world: MuJoCo scene built from a scenario, camera rendering and ground-truth boxes.

MuJoCo is used for rendering only (EGL on Mesa llvmpipe: no GPU needed); the robot's motion is
the Kobuki model of :mod:`semantic_vtr.sim.robot`. Every object is a mocap body so that objects
can be moved between runs; the camera rides on another mocap body.

Frames: world ``x`` east, ``y`` north, ``z`` up; ``base_link`` x forward, z up; the camera's
optical frame x right, y down, z forward (REP-103).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import cv2
import numpy as np
from numpy.typing import NDArray

from semantic_vtr.core.camera import PinholeCamera
from semantic_vtr.sim.assets import ConvertedModel, ensure_assets, load_model_specs, ModelSpec
from semantic_vtr.sim.scenario import Lighting, ObjectPlacement, Scenario
from semantic_vtr.sim.textures import write_textures

__all__ = ['SimWorld', 'GroundTruthBox', 'default_cache_dir', 'camera_model', 'T_base_cam']


def default_cache_dir() -> Path:
    """``$SEMANTIC_VTR_CACHE`` or ``.cache`` in the source tree (or ``~/.cache/semantic_vtr``)."""
    env = os.environ.get('SEMANTIC_VTR_CACHE')
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parents[2]
    if (repo / 'setup.py').is_file() and os.access(repo, os.W_OK):
        return repo / '.cache'
    return Path.home() / '.cache' / 'semantic_vtr'


@dataclass(frozen=True)
class GroundTruthBox:
    """A ground-truth box of one visible object (visible pixels of the segmentation pass)."""

    object_index: int
    name: str
    label: str
    class_id: int
    x_min: float
    y_min: float
    x_max: float
    y_max: float
    pixels: int  # visible pixels
    truncated: bool  # touches the image border
    distance_m: float

    @property
    def area_px(self) -> float:
        """The box's area [pixels^2]."""
        return (self.x_max - self.x_min) * (self.y_max - self.y_min)


def camera_model(scenario: Scenario) -> PinholeCamera:
    """The pinhole model matching the rendered images (principal point at the image centre)."""
    c = scenario.camera
    fy = (c.height / 2.0) / math.tan(c.fovy_rad / 2.0)
    return PinholeCamera(c.width, c.height, fy, fy, c.width / 2.0 - 0.5, c.height / 2.0 - 0.5,
                         'plumb_bob', (0.0, 0.0, 0.0, 0.0, 0.0))


def T_base_cam(scenario: Scenario) -> NDArray[np.float64]:  # noqa: N802
    """4x4 pose of the camera optical frame in ``base_link``."""
    c = scenario.camera
    # optical axes in base_link: z forward (+x), x right (-y), y down (-z); then pitch down
    R = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cp, sp = math.cos(c.pitch_rad), math.sin(c.pitch_rad)
    pitch = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])  # about base y
    T = np.eye(4)
    T[:3, :3] = pitch @ R
    T[:3, 3] = [c.forward_m, 0.0, c.height_m]
    return T


def _quat_wxyz_yaw(yaw: float) -> str:
    return f'{math.cos(yaw / 2):.6f} 0 0 {math.sin(yaw / 2):.6f}'


class SimWorld:
    """The scenario's room in MuJoCo, with an RGB and a segmentation renderer.

    Args:
        scenario: the room and camera.
        cache_dir: where converted assets and textures live (built when missing).
        segmentation: also create the segmentation renderer (ground-truth boxes).
    """

    def __init__(self, scenario: Scenario, cache_dir: Path | None = None,
                 segmentation: bool = True, models_yaml: Path | None = None) -> None:
        import mujoco
        self._mj = mujoco
        # MuJoCo keeps decoded meshes and textures in a process-wide cache (500 MB capacity) to
        # load them faster the next time: ~85 MB resident for this room, for 0.3 s per world
        mujoco.mj_setCacheCapacity(mujoco.mj_getCache(), 0)
        self.scenario = scenario
        self.cache_dir = cache_dir or default_cache_dir()
        cfg = models_yaml or Path(__file__).resolve().parents[2] / 'config' / 'sim_models.yaml'
        if not cfg.is_file():
            from semantic_vtr.share import config_path
            cfg = config_path('sim_models.yaml')
        self.specs: dict[str, ModelSpec] = load_model_specs(cfg)
        keys = sorted({o.model for o in scenario.objects})
        self.models: dict[str, ConvertedModel] = ensure_assets(self.specs, self.cache_dir, keys)
        self.textures = write_textures(self.cache_dir / 'textures', scenario.texture_seed)
        self.camera = camera_model(scenario)
        self.T_base_cam = T_base_cam(scenario)
        xml = self._mjcf()
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        c = scenario.camera
        self._rgb = mujoco.Renderer(self.model, c.height, c.width)
        self._seg = None
        if segmentation:
            self._seg = mujoco.Renderer(self.model, c.height, c.width)
            self._seg.enable_segmentation_rendering()
        self._cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, 'robot_camera')
        self._robot_mocap = self.model.body_mocapid[
            mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, 'robot')]
        self._object_mocap = [self.model.body_mocapid[mujoco.mj_name2id(
            self.model, mujoco.mjtObj.mjOBJ_BODY, f'obj_{i}')] for i in range(len(self.objects))]
        geom_obj = np.full(self.model.ngeom, -1, dtype=np.int64)
        for g in range(self.model.ngeom):
            name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g) or ''
            if name.startswith('obj_'):
                geom_obj[g] = int(name.split('_')[1])
        self._geom_to_object = geom_obj
        if scenario.lighting is not None:
            self.set_lighting(scenario.lighting)
        self.set_robot_pose(0.0, 0.0, 0.0)

    def set_lighting(self, lighting: Lighting) -> None:
        """Every light, the headlight and the walls' glow scaled by the intensity and tinted
        by the colour temperature; the key light turned to come from its azimuth."""
        mj, m = self._mj, self.model
        if not hasattr(self, '_lights_built'):  # what the MJCF built (a second call restarts)
            self._lights_built = (m.light_diffuse.copy(), m.light_dir.copy(),
                                  m.vis.headlight.diffuse.copy(), m.vis.headlight.ambient.copy(),
                                  m.mat_emission.copy())
        diffuse, direction, head_d, head_a, emission = self._lights_built
        tint = np.array(lighting.rgb) * lighting.intensity
        m.light_diffuse[:] = diffuse * tint
        m.vis.headlight.diffuse[:] = head_d * tint
        m.vis.headlight.ambient[:] = head_a * tint
        m.mat_emission[:] = emission * lighting.intensity
        sun = mj.mj_name2id(m, mj.mjtObj.mjOBJ_LIGHT, 'sun')
        m.light_dir[:] = direction
        if lighting.key_light_azimuth_deg is not None and sun >= 0:
            a = math.radians(lighting.key_light_azimuth_deg)  # it comes from there: points away
            horizontal = math.hypot(direction[sun][0], direction[sun][1])
            m.light_dir[sun] = (-horizontal * math.cos(a), -horizontal * math.sin(a),
                                direction[sun][2])

    # ------------------------------------------------------------------ scene
    @property
    def objects(self) -> tuple[ObjectPlacement, ...]:
        return self.scenario.objects

    def object_label(self, index: int) -> tuple[str, int]:
        spec = self.specs[self.objects[index].model]
        return spec.label, spec.class_id

    def object_centre(self, index: int) -> NDArray[np.float64]:
        """Centre of the object's bounding box in the world [m]."""
        o = self.objects[index]
        pos = self.data.mocap_pos[self._object_mocap[index]]
        return np.array([pos[0], pos[1], o.z + self.models[o.model].size_m[2] / 2.0])

    def _object_placement(self, index: int) -> tuple[NDArray[np.float64], float]:
        """Where the object's mocap body is now: its position and its yaw [rad]."""
        mid = self._object_mocap[index]
        q = self.data.mocap_quat[mid]
        return self.data.mocap_pos[mid], 2.0 * math.atan2(q[3], q[0])

    def object_corners(self, index: int) -> NDArray[np.float64]:
        """The 8 corners of the object's oriented bounding box in the world, ``(8, 3)``."""
        o = self.objects[index]
        sx, sy, sz = self.models[o.model].size_m
        pos, yaw = self._object_placement(index)
        local = np.array([[x, y, z] for x in (-sx / 2, sx / 2) for y in (-sy / 2, sy / 2)
                          for z in (0.0, sz)])
        c, s = math.cos(yaw), math.sin(yaw)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
        return local @ R.T + np.array([pos[0], pos[1], pos[2]])

    def object_vertices(self, index: int) -> NDArray[np.float64]:
        """World coordinates of every mesh vertex of the object, ``(V, 3)``."""
        m, d = self.model, self.data
        out = []
        for g in np.flatnonzero(self._geom_to_object == index):
            mesh = m.geom_dataid[g]
            adr, num = m.mesh_vertadr[mesh], m.mesh_vertnum[mesh]
            local = m.mesh_vert[adr:adr + num].astype(np.float64)
            out.append(local @ d.geom_xmat[g].reshape(3, 3).T + d.geom_xpos[g])
        return np.concatenate(out) if out else np.zeros((0, 3))

    def model_footprints(self, max_z_m: float) -> dict[str, tuple[float, float, float, float]]:
        """Per model in the room: the extent ``(x0, x1, y0, y1)`` [m], in the object's own
        frame, of its mesh vertices below ``max_z_m`` above the floor -- what a ground robot's
        base can touch (a plant's pot and lowest leaves, not its crown); models with no part
        that low are left out."""
        out: dict[str, tuple[float, float, float, float]] = {}
        for i, o in enumerate(self.objects):
            if o.model in out:
                continue
            v = self.object_vertices(i)
            pos, yaw = self._object_placement(i)
            low = v[v[:, 2] < max_z_m, :2] - pos[:2]
            if not len(low):
                continue
            c, s = math.cos(yaw), math.sin(yaw)
            lx, ly = c * low[:, 0] + s * low[:, 1], -s * low[:, 0] + c * low[:, 1]
            out[o.model] = (float(lx.min()), float(lx.max()), float(ly.min()), float(ly.max()))
        return out

    def move_object(self, index: int, x: float, y: float, yaw_rad: float) -> None:
        mid = self._object_mocap[index]
        self.data.mocap_pos[mid][:2] = (x, y)
        self.data.mocap_quat[mid] = [math.cos(yaw_rad / 2), 0, 0, math.sin(yaw_rad / 2)]
        self._update()

    def set_robot_pose(self, x: float, y: float, yaw_rad: float) -> None:
        """Place ``base_link`` on the floor at (x, y) facing ``yaw_rad``."""
        self.data.mocap_pos[self._robot_mocap] = (x, y, 0.0)
        self.data.mocap_quat[self._robot_mocap] = (math.cos(yaw_rad / 2), 0.0, 0.0,
                                                   math.sin(yaw_rad / 2))
        self._robot_pose = (x, y, yaw_rad)
        self._update()

    def _update(self) -> None:
        self._mj.mj_kinematics(self.model, self.data)
        self._mj.mj_camlight(self.model, self.data)

    def T_world_cam(self) -> NDArray[np.float64]:  # noqa: N802
        """4x4 pose of the camera optical frame in the world."""
        x, y, yaw = self._robot_pose
        T = np.eye(4)
        c, s = math.cos(yaw), math.sin(yaw)
        T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        T[:3, 3] = [x, y, 0.0]
        return T @ self.T_base_cam

    # ------------------------------------------------------------------ rendering
    def render_rgb(self, rng: np.random.Generator | None = None) -> NDArray[np.uint8]:
        """BGR uint8 image ``(H, W, 3)`` from the robot camera, with the scenario's image effects."""
        self._rgb.update_scene(self.data, camera=self._cam_id)
        rgb = self._rgb.render()
        img = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        c = self.scenario.camera
        if c.exposure != 1.0:
            img = cv2.convertScaleAbs(img, alpha=c.exposure)
        if c.blur_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), c.blur_px)
        if c.noise_sigma > 0:
            r = rng or np.random.default_rng()
            noisy = img.astype(np.float32) + r.normal(0.0, c.noise_sigma, img.shape)
            img = np.clip(noisy, 0, 255).astype(np.uint8)
        return img

    def render_object_ids(self) -> NDArray[np.int64]:
        """Per-pixel object index (-1: floor, walls, nothing), ``(H, W)``."""
        if self._seg is None:
            raise RuntimeError('SimWorld was created without segmentation')
        self._seg.update_scene(self.data, camera=self._cam_id)
        seg = self._seg.render()
        geom = seg[:, :, 0].astype(np.int64)
        is_geom = seg[:, :, 1] == int(self._mj.mjtObj.mjOBJ_GEOM)
        out = np.full(geom.shape, -1, dtype=np.int64)
        valid = is_geom & (geom >= 0) & (geom < len(self._geom_to_object))
        out[valid] = self._geom_to_object[geom[valid]]
        return out

    def ground_truth_boxes(self, min_pixels: int = 20) -> list[GroundTruthBox]:
        """Visible-pixel boxes of every object in view (one segmentation render)."""
        ids = self.render_object_ids()
        h, w = ids.shape
        flat = ids.reshape(-1)
        sel = flat >= 0
        if not sel.any():
            return []
        obj = flat[sel]
        pix = np.flatnonzero(sel)
        ys, xs = pix // w, pix % w
        n = len(self.objects)
        counts = np.bincount(obj, minlength=n)
        x_min = np.full(n, w)
        y_min = np.full(n, h)
        x_max = np.full(n, -1)
        y_max = np.full(n, -1)
        np.minimum.at(x_min, obj, xs)
        np.minimum.at(y_min, obj, ys)
        np.maximum.at(x_max, obj, xs)
        np.maximum.at(y_max, obj, ys)
        T_cam_world = np.linalg.inv(self.T_world_cam())
        boxes = []
        for i in np.flatnonzero(counts >= min_pixels):
            label, cid = self.object_label(int(i))
            centre_cam = T_cam_world[:3, :3] @ self.object_centre(int(i)) + T_cam_world[:3, 3]
            boxes.append(GroundTruthBox(
                int(i), self.objects[i].name, label, cid, float(x_min[i]), float(y_min[i]),
                float(x_max[i] + 1), float(y_max[i] + 1), int(counts[i]),
                bool(x_min[i] <= 0 or y_min[i] <= 0 or x_max[i] >= w - 1 or y_max[i] >= h - 1),
                float(np.linalg.norm(centre_cam))))
        return boxes

    def silhouette_pixels(self, indices: list[int]) -> dict[int, int]:
        """Pixels each object would cover with every other object removed (one segmentation
        render per object; for occlusion statistics in benchmarks, not per frame)."""
        saved = self.data.mocap_pos.copy()
        out = {}
        try:
            for i in indices:
                for j, mid in enumerate(self._object_mocap):
                    self.data.mocap_pos[mid][2] = saved[mid][2] if j == i else -100.0
                self._update()
                out[i] = int((self.render_object_ids() == i).sum())
        finally:
            self.data.mocap_pos[:] = saved
            self._update()
        return out

    def close(self) -> None:
        self._rgb.close()
        if self._seg is not None:
            self._seg.close()

    # ------------------------------------------------------------------ MJCF
    def _mjcf(self) -> str:
        sc = self.scenario
        sx, sy = sc.room_size
        hx, hy, wh = sx / 2.0, sy / 2.0, sc.wall_height
        tex = {k: quoteattr(str(v)) for k, v in self.textures.items()}
        assets = [
            f'<texture name="t_floor" type="2d" file={tex["floor"]}/>',
            f'<material name="m_floor" texture="t_floor" texrepeat="{sx / 2.4:.2f} {sy / 2.4:.2f}"'
            ' texuniform="false" specular="0.1" shininess="0.1"/>',
            f'<texture name="t_ceiling" type="2d" file={tex["ceiling"]}/>',
            f'<material name="m_ceiling" texture="t_ceiling" texrepeat="{sx:.1f} {sy:.1f}"/>',
        ]
        for wall in ('north', 'south', 'east', 'west'):
            assets.append(f'<texture name="t_{wall}" type="2d" file={tex["wall_" + wall]}/>')
            assets.append(f'<material name="m_{wall}" texture="t_{wall}" texrepeat="1 1" '
                          'specular="0.05" emission="0.35"/>')
        for key, model in self.models.items():
            for j, part in enumerate(model.parts):
                mesh = quoteattr(str(model.directory / part['mesh']))
                assets.append(f'<mesh name="{key}_{j}" file={mesh} inertia="shell"/>')
                if part['texture']:
                    t = quoteattr(str(model.directory / part['texture']))
                    assets.append(f'<texture name="t_{key}_{j}" type="2d" file={t}/>')
                    assets.append(f'<material name="m_{key}_{j}" texture="t_{key}_{j}" '
                                  f'rgba="{" ".join(f"{c:.3f}" for c in part["rgba"])}" '
                                  'specular="0.2"/>')
                else:
                    assets.append(f'<material name="m_{key}_{j}" rgba="'
                                  f'{" ".join(f"{c:.3f}" for c in part["rgba"])}" '
                                  'specular="0.2"/>')
        walls = [  # (name, pos, xyaxes: texture x along the wall, y up; normal into the room)
            ('north', f'0 {hy} {wh / 2}', '1 0 0 0 0 1', hx),
            ('south', f'0 {-hy} {wh / 2}', '-1 0 0 0 0 1', hx),
            ('east', f'{hx} 0 {wh / 2}', '0 -1 0 0 0 1', hy),
            ('west', f'{-hx} 0 {wh / 2}', '0 1 0 0 0 1', hy),
        ]
        body = [f'<geom name="floor" type="plane" size="{hx} {hy} 0.1" material="m_floor"/>',
                f'<geom name="ceiling" type="plane" size="{hx} {hy} 0.1" pos="0 0 {wh}" '
                'zaxis="0 0 -1" material="m_ceiling"/>']
        for name, pos, axes, half in walls:
            # the plane's normal is x cross y of its frame: flip x so that it faces inwards
            xa = [float(v) for v in axes.split()[:3]]
            xyaxes = ' '.join(f'{-v:g}' for v in xa) + ' 0 0 1'
            body.append(f'<geom name="wall_{name}" type="plane" size="{half} {wh / 2} 0.1" '
                        f'pos="{pos}" xyaxes="{xyaxes}" material="m_{name}"/>')
        body.append('<light name="sun" directional="true" pos="0 0 3" dir="0.3 0.2 -1" '
                    'diffuse="0.45 0.45 0.45" castshadow="false"/>')
        body.append(f'<light name="lamp" pos="0 0 {wh - 0.1}" dir="0 0 -1" '
                    'diffuse="0.35 0.35 0.33" castshadow="false" attenuation="1 0.05 0"/>')
        for k, pr in enumerate(sc.props):
            sx_, sy_, sz_ = pr.size
            body.append(f'<geom name="prop_{k}" type="box" size="{sx_ / 2} {sy_ / 2} {sz_ / 2}" '
                        f'pos="{pr.x} {pr.y} {pr.z + sz_ / 2}" quat="{_quat_wxyz_yaw(pr.yaw_rad)}" '
                        f'rgba="{" ".join(f"{c:.3f}" for c in pr.rgba)}" contype="0" '
                        'conaffinity="0"/>')
        for i, o in enumerate(sc.objects):
            model = self.models[o.model]
            geoms = ''.join(
                f'<geom name="obj_{i}_{j}" type="mesh" mesh="{o.model}_{j}" '
                f'material="m_{o.model}_{j}" contype="0" conaffinity="0"/>'
                for j in range(len(model.parts)))
            body.append(f'<body name="obj_{i}" mocap="true" pos="{o.x} {o.y} {o.z}" '
                        f'quat="{_quat_wxyz_yaw(o.yaw_rad)}">{geoms}</body>')
        # MuJoCo cameras look along -z with y up: optical frame = (x, -y, -z) of the MuJoCo one
        T = self.T_base_cam
        xaxis = T[:3, 0]
        yaxis = -T[:3, 1]
        cam = sc.camera
        body.append(
            '<body name="robot" mocap="true" pos="0 0 0">'
            f'<camera name="robot_camera" pos="{T[0, 3]} {T[1, 3]} {T[2, 3]}" '
            f'xyaxes="{" ".join(f"{v:.6f}" for v in np.concatenate([xaxis, yaxis]))}" '
            f'fovy="{math.degrees(cam.fovy_rad):.6f}"/></body>')
        return (
            '<mujoco model="semantic_vtr_room">'
            '<compiler angle="radian" inertiafromgeom="false"/>'
            '<option gravity="0 0 0"/>'
            '<visual><headlight ambient="0.6 0.6 0.6" diffuse="0.4 0.4 0.4" '
            'specular="0.05 0.05 0.05"/><quality shadowsize="0"/>'
            f'<global offwidth="{max(cam.width, 640)}" offheight="{max(cam.height, 480)}"/>'
            '<map znear="0.02" zfar="30"/></visual>'
            f'<asset>{"".join(assets)}</asset>'
            f'<worldbody>{"".join(body)}</worldbody></mujoco>')

