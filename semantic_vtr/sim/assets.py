"""Furniture assets: Sweet Home 3D catalogue models (Debian ``sweethome3d-furniture``) -> MuJoCo.

Each OBJ+MTL model is split into one mesh per material (parts of equal colour and texture merged,
so an object costs few geoms), its catalogue ``modelRotation`` applied, its bounding box scaled
per axis to the catalogue width / height / depth (cm -> m), turned from Y-up to Z-up with the
object's front along +x, and set on the floor (base at z = 0, centred in x and y). Textures become
PNG files (MuJoCo reads PNG only). The result is cached under ``<cache>/assets/<key>/`` with a
``manifest.json``; :func:`ensure_assets` rebuilds what is missing.
"""
from __future__ import annotations

import contextlib
from dataclasses import dataclass
import io
import json
import logging
import os
from pathlib import Path
import re
import shutil
from typing import Any
import zipfile

import cv2
import numpy as np
from numpy.typing import NDArray
import yaml

from semantic_vtr.errors import ConfigError

__all__ = ['FURNITURE_DIR', 'ModelSpec', 'ConvertedModel', 'load_model_specs', 'ensure_assets',
           'convert_model']

LOG = logging.getLogger(__name__)

FURNITURE_DIR = Path('/usr/share/sweethome3d/furniture')
_MAX_TEXTURE_PX = 512
_ASSET_FORMAT = 3  # bump to rebuild every cached model after a change of this converter


@dataclass(frozen=True)
class ModelSpec:
    """One furniture model of ``config/sim_models.yaml``."""

    key: str
    library: str  # .sh3f file stem, e.g. 'BlendSwap-CC-0'
    model_id: str  # catalogue id suffix, e.g. 'chair2'
    label: str  # COCO label the detector should give it
    class_id: int  # COCO-80 id (0-based)
    licence: str
    scale: float = 1.0  # extra uniform scale on top of the catalogue size


@dataclass(frozen=True)
class ConvertedModel:
    """A converted model: its parts and its size (metres, Z-up, front along +x)."""

    key: str
    directory: Path
    parts: tuple[dict[str, Any], ...]  # {'mesh': file, 'rgba': [4], 'texture': file or None}
    size_m: tuple[float, float, float]  # extent along x (depth), y (width), z (height)
    creator: str
    licence: str
    name: str


def load_model_specs(path: Path) -> dict[str, ModelSpec]:
    """Read the model catalogue YAML (``models: {key: {library, id, label, class_id, ...}}``)."""
    try:
        doc = yaml.safe_load(Path(path).read_text())
        specs = {}
        for key, m in doc['models'].items():
            specs[key] = ModelSpec(key, str(m['library']), str(m['id']), str(m['label']),
                                   int(m['class_id']), str(m.get('licence', '')),
                                   float(m.get('scale', 1.0)))
        return specs
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise ConfigError(f'{path}: invalid model catalogue: {err!r}') from err


# ----------------------------------------------------------------------------- catalogue
def _catalogue(library: Path) -> tuple[zipfile.ZipFile, dict[str, dict[str, str]]]:
    zf = zipfile.ZipFile(library)
    text = zf.read('PluginFurnitureCatalog.properties').decode('utf-8', 'replace')
    entries: dict[str, dict[str, str]] = {}
    for line in text.splitlines():
        m = re.match(r'^(\w+)#(\d+)=(.*)$', line)
        if m:
            entries.setdefault(m.group(2), {})[m.group(1)] = m.group(3).strip()
    by_id = {}
    for entry in entries.values():
        if 'id' in entry:
            by_id[entry['id'].split('#')[-1]] = entry
    return zf, by_id


# ----------------------------------------------------------------------------- OBJ/MTL
def _parse_mtl(text: str) -> dict[str, dict[str, Any]]:
    mats: dict[str, dict[str, Any]] = {}
    cur: dict[str, Any] | None = None
    for raw in text.splitlines():
        parts = raw.strip().split(None, 1)
        if not parts:
            continue
        key, rest = parts[0], (parts[1] if len(parts) > 1 else '')
        if key == 'newmtl':
            cur = mats.setdefault(rest.strip(), {'Kd': (0.8, 0.8, 0.8), 'd': 1.0, 'map_Kd': None})
        elif cur is None:
            continue
        elif key == 'Kd':
            vals = [float(v) for v in rest.split()[:3]]
            if len(vals) == 3:
                cur['Kd'] = tuple(vals)
        elif key == 'd':
            cur['d'] = float(rest.split()[0])
        elif key == 'Tr':
            cur['d'] = 1.0 - float(rest.split()[0])
        elif key == 'map_Kd':
            cur['map_Kd'] = rest.split()[-1]
    return mats


def _parse_obj(text: str) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                                   dict[str, list[tuple[int, int, int]]], str | None]:
    """Vertices, texcoords, normals and per-material triangle corners (v, vt, vn indices)."""
    vs: list[list[float]] = []
    vts: list[list[float]] = []
    vns: list[list[float]] = []
    faces: dict[str, list[tuple[int, int, int]]] = {}
    current = '__default__'
    mtllib = None
    for raw in text.splitlines():
        if not raw or raw[0] == '#':
            continue
        parts = raw.split()
        if not parts:
            continue
        tag = parts[0]
        if tag == 'v':
            vs.append([float(x) for x in parts[1:4]])
        elif tag == 'vt':
            vts.append([float(x) for x in parts[1:3]] if len(parts) >= 3 else [0.0, 0.0])
        elif tag == 'vn':
            vns.append([float(x) for x in parts[1:4]])
        elif tag == 'usemtl':
            current = parts[1] if len(parts) > 1 else '__default__'
        elif tag == 'mtllib' and len(parts) > 1:
            mtllib = raw.split(None, 1)[1].strip()
        elif tag == 'f':
            corners = []
            for token in parts[1:]:
                idx = token.split('/')
                v = int(idx[0])
                vt = int(idx[1]) if len(idx) > 1 and idx[1] else 0
                vn = int(idx[2]) if len(idx) > 2 and idx[2] else 0
                v = v - 1 if v > 0 else len(vs) + v
                vt = vt - 1 if vt > 0 else (len(vts) + vt if vt < 0 else -1)
                vn = vn - 1 if vn > 0 else (len(vns) + vn if vn < 0 else -1)
                corners.append((v, vt, vn))
            tri = faces.setdefault(current, [])
            for k in range(1, len(corners) - 1):  # fan triangulation
                tri += [corners[0], corners[k], corners[k + 1]]
    return (np.array(vs, dtype=np.float64).reshape(-1, 3),
            np.array(vts, dtype=np.float64).reshape(-1, 2),
            np.array(vns, dtype=np.float64).reshape(-1, 3), faces, mtllib)


def _write_obj(path: Path, v: NDArray[np.float64], vt: NDArray[np.float64] | None,
               vn: NDArray[np.float64] | None, tris: NDArray[np.int64]) -> None:
    out = io.StringIO()
    np.savetxt(out, v, fmt='v %.5f %.5f %.5f')
    if vt is not None:
        np.savetxt(out, vt, fmt='vt %.5f %.5f')
    if vn is not None:
        np.savetxt(out, vn, fmt='vn %.4f %.4f %.4f')
    idx = tris + 1
    if vt is not None and vn is not None:
        fmt = 'f %d/%d/%d %d/%d/%d %d/%d/%d'
        np.savetxt(out, np.repeat(idx, 3, axis=1), fmt=fmt)
    elif vt is not None:
        np.savetxt(out, np.repeat(idx, 2, axis=1), fmt='f %d/%d %d/%d %d/%d')
    elif vn is not None:
        np.savetxt(out, np.repeat(idx, 2, axis=1), fmt='f %d//%d %d//%d %d//%d')
    else:
        np.savetxt(out, idx, fmt='f %d %d %d')
    path.write_text(out.getvalue())


def _texture_png(zf: zipfile.ZipFile, folder: str, name: str, out: Path) -> bool:
    candidates = [n for n in zf.namelist() if n.startswith(folder) and
                  n.rsplit('/', 1)[-1].lower() == name.rsplit('/', 1)[-1].lower()]
    if not candidates:
        return False
    img = cv2.imdecode(np.frombuffer(zf.read(candidates[0]), np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        return False
    h, w = img.shape[:2]
    s = min(1.0, _MAX_TEXTURE_PX / max(h, w))
    if s < 1.0:
        img = cv2.resize(img, (max(1, int(w * s)), max(1, int(h * s))),
                         interpolation=cv2.INTER_AREA)
    return bool(cv2.imwrite(str(out), img))


def convert_model(spec: ModelSpec, out_dir: Path,
                  furniture_dir: Path = FURNITURE_DIR) -> ConvertedModel:
    """Convert one catalogue model into ``out_dir`` (per-material OBJ meshes + PNG textures)."""
    library = furniture_dir / f'{spec.library}.sh3f'
    if not library.is_file():
        raise ConfigError(f'furniture library {library} not found: install the Debian package '
                          f'sweethome3d-furniture (make setup does)')
    zf, by_id = _catalogue(library)
    if spec.model_id not in by_id:
        raise ConfigError(f'model {spec.model_id!r} is not in {library.name}')
    entry = by_id[spec.model_id]
    model_path = entry['model'].lstrip('/')
    folder = model_path.rsplit('/', 1)[0] + '/'
    v, vt, vn, faces, mtllib = _parse_obj(zf.read(model_path).decode('utf-8', 'replace'))
    mats: dict[str, dict[str, Any]] = {}
    if mtllib:
        try:
            mats = _parse_mtl(zf.read(folder + mtllib).decode('utf-8', 'replace'))
        except KeyError:
            LOG.warning('%s: material library %s missing', spec.key, mtllib)
    # catalogue rotation, then per-axis scaling of the bounding box to the catalogue size
    rot = np.array([float(x) for x in entry.get('modelRotation', '1 0 0 0 1 0 0 0 1').split()]
                   ).reshape(3, 3)
    used = np.unique(np.array([c[0] for tri in faces.values() for c in tri], dtype=np.int64))
    pts = v @ rot.T
    lo, hi = pts[used].min(axis=0), pts[used].max(axis=0)
    size_sh = np.array([float(entry['width']), float(entry['height']), float(entry['depth'])]
                       ) / 100.0 * spec.scale
    scale = size_sh / np.maximum(hi - lo, 1e-9)
    pts = (pts - (lo + hi) / 2.0) * scale
    # SH3D (x right, y up, z front) -> ours (x front, y left... ) : (x, y, z) -> (z, x, y)
    perm = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    pts = pts @ perm.T
    pts[:, 2] -= pts[used, 2].min()
    normals = None
    if len(vn):
        nrm = (vn @ rot.T) / np.where(scale == 0, 1, scale)
        nrm = nrm @ perm.T
        normals = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    out_dir.mkdir(parents=True, exist_ok=True)
    # group materials: same texture, or same colour (rounded) when untextured
    groups: dict[tuple[Any, ...], list[tuple[int, int, int]]] = {}
    group_info: dict[tuple[Any, ...], dict[str, Any]] = {}
    for name, tri in faces.items():
        mat = mats.get(name, {'Kd': (0.7, 0.7, 0.7), 'd': 1.0, 'map_Kd': None})
        tex = mat.get('map_Kd')
        rgba = tuple(round(c * 8) / 8 for c in mat['Kd']) + (round(float(mat['d']), 1),)
        key = ('tex', tex) if tex else ('rgb', rgba)
        groups.setdefault(key, []).extend(tri)
        group_info.setdefault(key, {'texture': tex, 'rgba': rgba})
    parts = []
    for i, (key, corners) in enumerate(groups.items()):
        info = group_info[key]
        c = np.array(corners, dtype=np.int64)
        tex_file = None
        if info['texture'] and (c[:, 1] >= 0).all() and len(vt):
            tex_file = f'tex{i}.png'
            if not _texture_png(zf, folder, info['texture'], out_dir / tex_file):
                tex_file = None
        keep_vt = tex_file is not None
        keep_vn = normals is not None and bool((c[:, 2] >= 0).all())
        cols = [c[:, 0]] + ([c[:, 1]] if keep_vt else []) + ([c[:, 2]] if keep_vn else [])
        combo = np.stack(cols, axis=1)
        uniq, inverse = np.unique(combo, axis=0, return_inverse=True)
        tris = inverse.reshape(-1, 3)
        # drop degenerate triangles (MuJoCo rejects meshes made only of them)
        a, b, cc = (pts[uniq[tris[:, k], 0]] for k in range(3))
        area = np.linalg.norm(np.cross(b - a, cc - a), axis=1)
        tris = tris[area > 1e-12]
        if len(tris) == 0:
            continue
        mesh_file = f'part{i}.obj'
        _write_obj(out_dir / mesh_file, pts[uniq[:, 0]],
                   vt[uniq[:, 1]] if keep_vt else None,
                   normals[uniq[:, -1]] if keep_vn and normals is not None else None, tris)
        rgba = [1.0, 1.0, 1.0, info['rgba'][3]] if tex_file else list(info['rgba'])
        if rgba[3] < 0.15:
            rgba[3] = 0.15
        parts.append({'mesh': mesh_file, 'rgba': rgba, 'texture': tex_file})
    size = pts[used].max(axis=0) - pts[used].min(axis=0)
    manifest = {'format': _ASSET_FORMAT, 'key': spec.key, 'library': spec.library,
                'model_id': spec.model_id, 'name': entry.get('name', spec.model_id),
                'creator': entry.get('creator', ''), 'licence': spec.licence,
                'size_m': [float(s) for s in size], 'parts': parts}
    (out_dir / 'manifest.json').write_text(json.dumps(manifest, indent=1))
    return _from_manifest(out_dir, manifest)


def _from_manifest(directory: Path, manifest: dict[str, Any]) -> ConvertedModel:
    return ConvertedModel(manifest['key'], directory, tuple(manifest['parts']),
                          tuple(manifest['size_m']), manifest['creator'], manifest['licence'],
                          manifest['name'])  # type: ignore[arg-type]


def _cached(directory: Path) -> dict[str, Any] | None:
    """The manifest of a complete conversion in ``directory`` (None: none, stale or partial)."""
    try:
        manifest = json.loads((directory / 'manifest.json').read_text())
        if manifest.get('format') == _ASSET_FORMAT and all(
                (directory / p['mesh']).is_file() for p in manifest['parts']):
            return manifest
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    return None


def _install(tmp: Path, directory: Path) -> None:
    """Move a finished conversion in ``tmp`` to ``directory`` in one rename, a stale one there
    moved aside first; if another process installed its own meanwhile, ours is dropped."""
    if directory.exists() and _cached(directory) is None:
        old = directory.with_name(f'.{directory.name}.{os.getpid()}.old')
        with contextlib.suppress(OSError):
            directory.rename(old)
        shutil.rmtree(old, ignore_errors=True)
    try:
        tmp.rename(directory)
    except OSError:  # another process's complete conversion is there now
        shutil.rmtree(tmp, ignore_errors=True)


def ensure_assets(specs: dict[str, ModelSpec], cache_dir: Path, keys: list[str] | None = None,
                  furniture_dir: Path = FURNITURE_DIR) -> dict[str, ConvertedModel]:
    """Converted models for ``keys`` (default all), converting only those not yet cached. A
    conversion is written to a directory of its own and renamed into the cache when complete,
    so that an interrupted one or two benchmarks started together never leave a model half
    written."""
    out = {}
    for key in keys if keys is not None else list(specs):
        if key not in specs:
            raise ConfigError(f'unknown furniture model {key!r} (see config/sim_models.yaml)')
        directory = cache_dir / 'assets' / key
        manifest = _cached(directory)
        if manifest is None:
            LOG.info('converting furniture model %s', key)
            tmp = directory.with_name(f'.{key}.{os.getpid()}.tmp')
            shutil.rmtree(tmp, ignore_errors=True)
            convert_model(specs[key], tmp, furniture_dir)
            _install(tmp, directory)
            manifest = _cached(directory)
            if manifest is None:
                raise ConfigError(f'furniture model {key!r}: the conversion in {directory} '
                                  f'is incomplete')
        out[key] = _from_manifest(directory, manifest)
    return out
