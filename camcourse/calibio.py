"""Reading calibration photographs and saving calibrations (the own-camera lab, §2.2).

The notes' calibration (§2.2, eq. (4)) starts from photographs of a target and
ends with the numbers of eq. (3). This module is the input and output around
it, for :mod:`camcourse.lab`:

* photographs from a folder (``.jpg``, ``.jpeg``, ``.png``, ``.tif``,
  ``.tiff`` in any letter case) or from the bytes an ``ipywidgets.FileUpload``
  holds, turned upright by their EXIF orientation tag (phones store pictures
  sideways and only tag them), as grey arrays;
* a calibration saved as JSON (camcourse's own record) or as the YAML of
  OpenCV's ``cv::FileStorage`` (``camera_matrix``, ``distortion_coefficients``
  as OpenCV's calibration sample writes them), and read back.

Pillow does the image decoding (it comes with scikit-image).
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import re
from pathlib import Path

import numpy as np

__all__ = [
    "IMAGE_SUFFIXES",
    "Photo",
    "CalibrationRecord",
    "read_image",
    "read_photos",
    "photos_from_upload",
    "save_json",
    "load_json",
    "save_opencv_yaml",
    "load_opencv_yaml",
]

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".tif", ".tiff")


@dataclasses.dataclass(frozen=True, eq=False)
class Photo:
    """One calibration photograph, upright and grey (§2.2 Imaging).

    Attributes
    ----------
    name : str
        File name (no folder), used to name the view in every report.
    image : (H, W) ndarray
        ``uint8`` for 8-bit photographs, ``float`` in [0, 1] for deeper ones;
        EXIF orientation applied.
    rgb : (H, W, 3) uint8 ndarray or None
        The colour picture where there was one (for showing it undistorted).

    Examples
    --------
    >>> import numpy as np
    >>> p = Photo("a.png", np.zeros((4, 6), np.uint8), None)
    >>> p.name, p.size
    ('a.png', (6, 4))
    """

    name: str
    image: np.ndarray
    rgb: np.ndarray | None = None

    @property
    def size(self):
        """``(width, height)`` in pixels, OpenCV's ``imageSize`` order."""
        return (int(self.image.shape[1]), int(self.image.shape[0]))


def _open_upright(source):
    from PIL import Image, ImageOps

    img = Image.open(source)
    img.load()
    return ImageOps.exif_transpose(img)


def _to_photo(img, name):
    if img.mode in ("I;16", "I;16B", "I;16L", "I", "F"):
        a = np.asarray(img, dtype=np.float64)
        top = 65535.0 if img.mode.startswith("I;16") or a.max() > 255 else 255.0
        return Photo(name, np.clip(a / top, 0.0, 1.0), None)
    rgb = None
    if img.mode not in ("L", "1"):
        rgb = np.asarray(img.convert("RGB"))
    grey = np.asarray(img.convert("L"))
    return Photo(name, grey, rgb)


def read_image(source, name=None):
    """Read one photograph, upright (EXIF orientation applied) and grey.

    Parameters
    ----------
    source : str, Path, bytes or file object
        A file name, or the encoded bytes of a JPEG, PNG or TIFF.
    name : str, optional
        Name for the photo; default the file's name.

    Returns
    -------
    Photo

    Raises
    ------
    ValueError
        If the data is not an image Pillow can decode.

    Examples
    --------
    >>> import io
    >>> from PIL import Image
    >>> buf = io.BytesIO()
    >>> Image.new("RGB", (8, 5), (200, 10, 10)).save(buf, format="PNG")
    >>> p = read_image(buf.getvalue(), name="red.png")
    >>> p.image.shape, p.rgb.shape
    ((5, 8), (5, 8, 3))
    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        data, label = io.BytesIO(bytes(source)), name or "upload"
    elif isinstance(source, (str, Path)):
        data, label = str(source), name or Path(source).name
    else:
        data, label = source, name or getattr(source, "name", "image")
    try:
        img = _open_upright(data)
    except FileNotFoundError:
        raise ValueError(f"source: no such file {source!r}") from None
    except Exception as exc:  # Pillow raises several types for undecodable data
        raise ValueError(f"{label}: not an image Pillow can read ({type(exc).__name__}: {exc})") from None
    return _to_photo(img, str(label))


def read_photos(folder):
    """All photographs in a folder, sorted by name (§2.2, the lab's input).

    Parameters
    ----------
    folder : str or Path
        A directory; files ending in one of :data:`IMAGE_SUFFIXES` in any
        letter case (``IMG_0001.JPG``, ``scan.Tiff``) are read, others ignored.

    Returns
    -------
    list of Photo

    Raises
    ------
    ValueError
        If ``folder`` is not a directory or holds no photograph.

    Examples
    --------
    >>> from camcourse.lab import sample_photos_dir
    >>> photos = read_photos(sample_photos_dir())
    >>> len(photos), photos[0].name, photos[0].size
    (9, 'left01.jpg', (640, 480))
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"folder must be a directory of photographs, got {str(folder)!r}")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise ValueError(
            f"folder {str(folder)!r} holds no photograph (files ending in {', '.join(IMAGE_SUFFIXES)}, any case)"
        )
    return [read_image(p) for p in files]


def photos_from_upload(value):
    """Photographs from the ``value`` of an ``ipywidgets.FileUpload`` (§2.2, the lab's input).

    Parameters
    ----------
    value : tuple of dict, or dict
        ipywidgets 8's value (a tuple of dicts with ``name`` and ``content``)
        or ipywidgets 7's (a dict from name to a dict with ``content``).
        Files whose name does not end in an image suffix are skipped.

    Returns
    -------
    list of Photo
        Sorted by name.

    Examples
    --------
    >>> import io
    >>> from PIL import Image
    >>> buf = io.BytesIO()
    >>> Image.new("L", (6, 4), 128).save(buf, format="JPEG")
    >>> up = ({"name": "b.JPG", "content": memoryview(buf.getvalue())}, {"name": "notes.txt", "content": b"hi"})
    >>> [p.name for p in photos_from_upload(up)]
    ['b.JPG']
    """
    if isinstance(value, dict):
        items = [dict(v, name=k) for k, v in value.items()]
    elif isinstance(value, (list, tuple)):
        items = list(value)
    else:
        raise ValueError(f"value must be a FileUpload's value (tuple of dicts), got {type(value).__name__}")
    photos = []
    for item in items:
        if not isinstance(item, dict) or "name" not in item or "content" not in item:
            raise ValueError(
                f"value must hold dicts with 'name' and 'content' (a FileUpload's value), got {item!r:.80}"
            )
        if Path(item["name"]).suffix.lower() in IMAGE_SUFFIXES:
            photos.append(read_image(bytes(item["content"]), name=item["name"]))
    return sorted(photos, key=lambda p: p.name)


# ----------------------------------------------------------------------------------- results


@dataclasses.dataclass(frozen=True)
class CalibrationRecord:
    """A saved calibration: the intrinsics and how well they fit (eq. (3), §2.2).

    Attributes
    ----------
    K : (3, 3) ndarray
        ``[[s1, 0, pi1], [0, s2, pi2], [0, 0, 1]]``, OpenCV's camera matrix.
    dist : (5,) ndarray
        ``(k1, k2, p1, p2, k3)`` as OpenCV orders them (zeros beyond ``k1, k2``
        for the radial model).
    model : str
        ``"radial"`` or ``"opencv5"``.
    image_size : (int, int)
        ``(width, height)`` of the photographs, pixels.
    rms : float
        Reprojection rms, pixels (OpenCV's definition).
    per_view_rms : (V,) ndarray
    view_names : tuple of str
    std : (n,) ndarray
        Standard deviations of ``(pi1, pi2, s1, s2, k...)``.
    inner_corners : (int, int)
    square : float
        Side of one square, in the unit the extrinsics are in.

    Examples
    --------
    >>> rec = CalibrationRecord(K=np.diag([800.0, 800.0, 1.0]), dist=np.zeros(5), model="radial",
    ...                         image_size=(640, 480), rms=0.2)
    >>> rec.camera().s.tolist(), rec.camera().k.tolist()
    ([800.0, 800.0], [0.0, 0.0])
    """

    K: np.ndarray
    dist: np.ndarray
    model: str
    image_size: tuple
    rms: float
    per_view_rms: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    view_names: tuple = ()
    std: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))
    inner_corners: tuple = (0, 0)
    square: float = 1.0

    def camera(self, rotvec=(0.0, 0.0, 0.0), t=(0.0, 0.0, 0.0)):
        """The calibrated camera at a given pose (default: at the origin, looking along +z).

        Parameters
        ----------
        rotvec, t : (3,) array_like
            Pose as in :class:`camcourse.camera.Camera`.

        Returns
        -------
        Camera

        Examples
        --------
        >>> rec = CalibrationRecord(K=np.diag([800.0, 790.0, 1.0]), dist=np.array([-0.2, 0.1, 0, 0, 0]),
        ...                         model="radial", image_size=(640, 480), rms=0.2)
        >>> rec.camera().k.tolist()
        [-0.2, 0.1]
        """
        from .camera import Camera

        k = self.dist if self.model == "opencv5" else self.dist[:2]
        return Camera(rotvec=rotvec, t=t, pi=self.K[:2, 2], s=(self.K[0, 0], self.K[1, 1]), k=k)

    @classmethod
    def from_result(cls, result, image_size, view_names=(), inner_corners=(0, 0), square=1.0):
        """The record of a :class:`camcourse.calibration.MultiViewResult`.

        Parameters
        ----------
        result : MultiViewResult
        image_size : (int, int)
            ``(width, height)``.
        view_names : sequence of str
        inner_corners : (int, int)
        square : float

        Returns
        -------
        CalibrationRecord

        Examples
        --------
        >>> from camcourse.lab import calibrate_photos, load_sample_photos
        >>> cal = calibrate_photos(load_sample_photos()[:4], (9, 6))
        >>> rec = CalibrationRecord.from_result(cal.result, cal.image_size, cal.names)
        >>> rec.view_names[0], rec.dist.shape
        ('left01.jpg', (5,))
        """
        cam = result.cameras[0]
        K, dist, _, _ = cam.to_opencv()
        return cls(
            K=K,
            dist=dist,
            model=getattr(result, "model", "radial"),
            image_size=(int(image_size[0]), int(image_size[1])),
            rms=float(result.rms),
            per_view_rms=np.array(result.per_view_rms, float),
            view_names=tuple(view_names),
            std=np.array(result.std, float),
            inner_corners=tuple(int(v) for v in inner_corners),
            square=float(square),
        )


def _as_record(calibration):
    if isinstance(calibration, CalibrationRecord):
        return calibration
    record = getattr(calibration, "record", None)
    if callable(record):
        return record()
    raise ValueError(
        f"calibration must be a CalibrationRecord or a lab PhotoCalibration, got {type(calibration).__name__}"
    )


def _num(v):
    v = float(v)
    return v if math.isfinite(v) else None


def save_json(path, calibration):
    """Save a calibration as JSON (camcourse's record; §2.2 results, eq. (3) parameters).

    Parameters
    ----------
    path : str or Path
    calibration : CalibrationRecord or camcourse.lab.PhotoCalibration

    Returns
    -------
    Path
        The file written.

    Examples
    --------
    >>> import tempfile, os
    >>> rec = CalibrationRecord(K=np.diag([800.0, 800.0, 1.0]), dist=np.zeros(5), model="radial",
    ...                         image_size=(640, 480), rms=0.2)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = load_json(save_json(os.path.join(d, "cam.json"), rec))
    >>> back.image_size, back.rms
    ((640, 480), 0.2)
    """
    rec = _as_record(calibration)
    doc = {
        "format": "camcourse calibration 1",
        "model": rec.model,
        "image_size": list(rec.image_size),
        "camera_matrix": [[_num(v) for v in row] for row in rec.K],
        "distortion_coefficients": [_num(v) for v in rec.dist],
        "rms": _num(rec.rms),
        "per_view_rms": [_num(v) for v in rec.per_view_rms],
        "view_names": list(rec.view_names),
        "std": [_num(v) for v in rec.std],
        "inner_corners": list(rec.inner_corners),
        "square": _num(rec.square),
    }
    path = Path(path)
    path.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    return path


def _arr(values):
    return np.array([np.nan if v is None else v for v in values], float)


def load_json(path):
    """Read a calibration written by :func:`save_json` (§2.2 results).

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    CalibrationRecord

    Raises
    ------
    ValueError
        If the file is not such a record.

    Examples
    --------
    See :func:`save_json`.
    """
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        return CalibrationRecord(
            K=_arr(np.ravel(doc["camera_matrix"])).reshape(3, 3),
            dist=_arr(doc["distortion_coefficients"]),
            model=str(doc["model"]),
            image_size=tuple(int(v) for v in doc["image_size"]),
            rms=float(doc["rms"]),
            per_view_rms=_arr(doc.get("per_view_rms", [])),
            view_names=tuple(doc.get("view_names", [])),
            std=_arr(doc.get("std", [])),
            inner_corners=tuple(doc.get("inner_corners", (0, 0))),
            square=float(doc.get("square", 1.0)),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"path: {str(path)!r} is not a camcourse calibration JSON ({exc})") from None


def _yaml_matrix(name, a):
    a = np.atleast_2d(np.asarray(a, float))
    data = ", ".join(repr(float(v)) for v in a.ravel())
    return f"{name}: !!opencv-matrix\n   rows: {a.shape[0]}\n   cols: {a.shape[1]}\n   dt: d\n   data: [ {data} ]\n"


def save_opencv_yaml(path, calibration):
    """Save a calibration as the YAML of OpenCV's ``cv::FileStorage`` (§2.2 results).

    The keys are those of OpenCV's calibration sample: ``image_width``,
    ``image_height``, ``camera_matrix`` (3 x 3), ``distortion_coefficients``
    (1 x 5, ``k1, k2, p1, p2, k3``), ``avg_reprojection_error`` and
    ``per_view_reprojection_errors``; ``cv2.FileStorage(path,
    cv2.FILE_STORAGE_READ).getNode("camera_matrix").mat()`` reads them.

    Parameters
    ----------
    path : str or Path
    calibration : CalibrationRecord or camcourse.lab.PhotoCalibration

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, os
    >>> rec = CalibrationRecord(K=np.diag([800.0, 800.0, 1.0]), dist=np.r_[-0.2, 0.1, 0, 0, 0],
    ...                         model="radial", image_size=(640, 480), rms=0.2)
    >>> with tempfile.TemporaryDirectory() as d:
    ...     back = load_opencv_yaml(save_opencv_yaml(os.path.join(d, "cam.yml"), rec))
    >>> back.dist.tolist(), back.model
    ([-0.2, 0.1, 0.0, 0.0, 0.0], 'radial')
    """
    rec = _as_record(calibration)
    text = [
        "%YAML:1.0\n---\n",
        f"image_width: {int(rec.image_size[0])}\n",
        f"image_height: {int(rec.image_size[1])}\n",
        f"board_width: {int(rec.inner_corners[0])}\n",
        f"board_height: {int(rec.inner_corners[1])}\n",
        f"square_size: {float(rec.square)!r}\n",
        f"distortion_model: {json.dumps(rec.model)}\n",
        _yaml_matrix("camera_matrix", rec.K),
        _yaml_matrix("distortion_coefficients", np.asarray(rec.dist, float)[None]),
        f"avg_reprojection_error: {float(rec.rms)!r}\n",
    ]
    if len(rec.per_view_rms):
        text.append(_yaml_matrix("per_view_reprojection_errors", np.asarray(rec.per_view_rms, float)[:, None]))
    if rec.view_names:
        text.append("view_names: [ " + ", ".join(json.dumps(str(n)) for n in rec.view_names) + " ]\n")
    path = Path(path)
    path.write_text("".join(text), encoding="utf-8")
    return path


_KEY = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*):\s*(.*)$")


def load_opencv_yaml(path):
    """Read the calibration YAML that :func:`save_opencv_yaml` (or OpenCV's sample) writes (§2.2).

    Reads the subset of ``cv::FileStorage`` YAML used there: top-level
    scalars, ``!!opencv-matrix`` nodes and flow lists of strings.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    CalibrationRecord
        The model is ``"opencv5"`` when a tangential term or ``k3`` is nonzero,
        unless the file names it.

    Raises
    ------
    ValueError
        If ``camera_matrix`` or ``image_width``/``image_height`` is missing,
        or distortion terms beyond ``k3`` are nonzero.

    Examples
    --------
    See :func:`save_opencv_yaml`.
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    nodes, i = {}, 0
    while i < len(lines):
        m = _KEY.match(lines[i])
        i += 1
        if not m:
            continue
        key, rest = m.group(1), m.group(2).strip()
        if rest.startswith("!!opencv-matrix"):
            fields, body = {}, []
            while i < len(lines) and (lines[i].startswith(" ") or not lines[i].strip()):
                body.append(lines[i].strip())
                i += 1
            joined = " ".join(body)
            for f in ("rows", "cols"):
                fields[f] = int(re.search(rf"{f}:\s*(\d+)", joined).group(1))
            data = re.search(r"data:\s*\[(.*?)\]", joined, re.S).group(1)
            vals = np.array([float(v) for v in data.replace(",", " ").split()], float)
            nodes[key] = vals.reshape(fields["rows"], fields["cols"])
        elif rest.startswith("["):
            while "]" not in rest and i < len(lines):
                rest += " " + lines[i].strip()
                i += 1
            nodes[key] = json.loads(rest)
        elif rest.startswith('"'):
            nodes[key] = json.loads(rest)
        elif rest:
            try:
                nodes[key] = int(rest)
            except ValueError:
                try:
                    nodes[key] = float(rest)
                except ValueError:
                    nodes[key] = rest
    for need in ("camera_matrix", "image_width", "image_height"):
        if need not in nodes:
            raise ValueError(f"path: {str(path)!r} has no {need!r} node (not an OpenCV calibration file)")
    dist = np.ravel(nodes.get("distortion_coefficients", np.zeros(5)))
    if np.any(dist[5:] != 0):
        raise ValueError(
            f"path: distortion_coefficients has nonzero terms beyond k3 ({dist.tolist()}), "
            "which camcourse does not model"
        )
    d5 = np.zeros(5)
    d5[: min(5, dist.size)] = dist[:5]
    model = nodes.get("distortion_model", "opencv5" if np.any(d5[2:]) else "radial")
    per_view = np.ravel(nodes.get("per_view_reprojection_errors", np.zeros(0)))
    return CalibrationRecord(
        K=np.asarray(nodes["camera_matrix"], float).reshape(3, 3),
        dist=d5,
        model=str(model),
        image_size=(int(nodes["image_width"]), int(nodes["image_height"])),
        rms=float(nodes.get("avg_reprojection_error", np.nan)),
        per_view_rms=per_view,
        view_names=tuple(nodes.get("view_names", ())),
        inner_corners=(int(nodes.get("board_width", 0)), int(nodes.get("board_height", 0))),
        square=float(nodes.get("square_size", 1.0)),
    )
