"""Image output: multi-channel EXR (beauty + AOVs, parameters in the header) and PNG previews."""

from __future__ import annotations

import contextlib
import functools
import json
import os
import queue
import threading
import time

import numpy as np

from .color import srgb_encode


class OutputError(OSError):
    """The image could not be written."""


def _oiio():
    try:
        import OpenImageIO as oiio  # lazily: Blender ships its own build
    except ImportError as exc:  # a clear message (the CLI: exit 2), not a traceback
        raise OutputError(f"writing images needs OpenImageIO, which this Python lacks ({exc}): pip install openimageio") from exc
    return oiio


# OpenImageIO stamps an EXR with the time it was written (the capDate attribute) unless the spec
# names one: a fixed stamp makes a frame made twice the same bytes, which a farm that reruns a task
# or compares a worker's files relies on. The bake's inputs are in the kerr:* attributes instead.
EXR_DATETIME = "2000:01:01 00:00:00"


def write_exr(path: str, beauty: np.ndarray, aovs: dict[str, np.ndarray] | None = None, metadata: dict | None = None) -> None:
    """Write linear RGBA (half) plus named 32-bit float data channels and ``kerr:*`` header attributes.

    Half is what a texture of scene-referred radiance needs (11-bit mantissa, range to 65504) and
    halves the beauty's bytes. (OpenImageIO honours per-channel formats only where they
    differ, so the image's own format is half when the beauty is all there is.)"""
    oiio = _oiio()
    h, w = beauty.shape[:2]
    aovs = aovs or {}
    names = ["R", "G", "B", "A", *aovs]
    spec = oiio.ImageSpec(w, h, len(names), "float" if aovs else "half")
    spec.channelnames = tuple(names)
    if aovs:
        spec.channelformats = tuple([oiio.TypeDesc("half")] * 4 + [oiio.TypeDesc("float")] * len(aovs))
    spec.attribute("compression", "zip")
    spec.attribute("DateTime", EXR_DATETIME)
    for key, value in (metadata or {}).items():
        # Strings stay strings; everything else is JSON (floats keep their exact repr).
        text = value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)
        spec.attribute(f"kerr:{key}", text)
    if aovs:
        data = np.concatenate([np.asarray(beauty, np.float32)] + [np.asarray(a, np.float32)[..., None] for a in aovs.values()], axis=2)
    elif beauty.dtype in (np.float16, np.float32):
        data = beauty  # no copy: OpenImageIO writes half as it is and converts float32 (the same rounding)
    else:
        data = np.asarray(beauty, np.float32)
    _write(oiio, path, spec, data)


def view_channel(name: str, view: str, default: str) -> str:
    """OpenEXR multi-view channel name (ImfMultiView.h): the default view's channels keep their
    names, the others carry the view before the last component (``R`` → ``right.R``,
    ``disk.r`` → ``disk.right.r``)."""
    if view == default:
        return name
    head, dot, last = name.rpartition(".")
    return f"{head}{dot}{view}.{last}"


def write_multiview_exr(
    path: str, views: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]], metadata: dict | None = None
) -> None:
    """One single-part EXR holding every view (``views``: name → (beauty, aovs), the first the
    default view) as OpenEXR defines multi-view files: a ``multiView`` string-vector attribute
    naming the views and the channels named by :func:`view_channel`; RGBA half, AOVs float as
    :func:`write_exr`. Blender reads it as a multi-view image (one image per view)."""
    oiio = _oiio()
    names_v = list(views)
    default = names_v[0]
    h, w = next(iter(views.values()))[0].shape[:2]
    names, formats, planes = [], [], []
    for view, (beauty, aovs) in views.items():
        aovs = aovs or {}
        names += [view_channel(c, view, default) for c in ("R", "G", "B", "A", *aovs)]
        formats += [oiio.TypeDesc("half")] * 4 + [oiio.TypeDesc("float")] * len(aovs)
        planes += [beauty.astype(np.float32)] + [np.asarray(a, np.float32)[..., None] for a in aovs.values()]
    spec = oiio.ImageSpec(w, h, len(names), "float")
    spec.channelnames = tuple(names)
    spec.channelformats = tuple(formats)
    spec.attribute("compression", "zip")
    spec.attribute("multiView", oiio.TypeDesc(f"string[{len(names_v)}]"), tuple(names_v))
    spec.attribute("DateTime", EXR_DATETIME)
    for key, value in (metadata or {}).items():
        text = value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str)
        spec.attribute(f"kerr:{key}", text)
    _write(oiio, path, spec, np.concatenate(planes, axis=2))


def write_top_bottom_png(path: str, top: np.ndarray, bottom: np.ndarray, exposure: float = 0.0) -> None:
    """A stereo preview: ``top`` (the left eye, as VR players and 360° video expect) above ``bottom``."""
    write_png(path, np.concatenate([top, bottom], axis=0), exposure)


def to_preview(beauty: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """8-bit sRGB preview: exposure in stops, clip to [0, 1], sRGB encoding, round half to even
    (NaN: 0). A float32 image goes through :func:`srgb8_float32` (the same bytes, 10x faster)."""
    rgb = beauty[..., :3] * np.float32(2.0**exposure)
    return srgb8_float32(rgb) if rgb.dtype == np.float32 else _srgb8_levels(rgb).astype(np.uint8)


def _srgb8_levels(x: np.ndarray) -> np.ndarray:
    """rint(255·srgb_encode(x)) by the formula, NaN giving 0 (as the cast does), as int16."""
    with np.errstate(invalid="ignore"):
        return np.nan_to_num(np.rint(srgb_encode(x) * 255.0)).astype(np.int16)


SRGB8_SHIFT = 16  # float32 bit patterns per table bucket: 2^16, 0.8% of a value (an sRGB step: ≥ 0.9%)


@functools.lru_cache(maxsize=1)
def srgb8_table() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(base, step, threshold) per bucket of 2^16 consecutive non-negative float32 bit patterns:
    the level rint(255·srgb_encode(x)) at the bucket's first value, and the bit pattern from
    which it changes by ``step`` within the bucket (2^31: none). The level is a non-decreasing
    step function of x with steps at least 0.9% of x apart, so a bucket holds at most one (built
    by bisection over the exact float64 formula, and asserted); the bucket of +inf ends in NaNs,
    which give 0 as the formula's cast does."""
    def level(bits: np.ndarray) -> np.ndarray:
        return _srgb8_levels(bits.astype(np.int32).view(np.float32))

    n = 1 << (31 - SRGB8_SHIFT)
    first = np.arange(n, dtype=np.int64) << SRGB8_SHIFT
    last = first + (1 << SRGB8_SHIFT) - 1
    base, end = level(first), level(last)
    step = (end - base).astype(np.int16)
    lo, hi = first.copy(), last.copy()  # level(lo) == base, level(hi) == end, where they differ
    change = step != 0
    while np.any(hi[change] - lo[change] > 1):
        mid = (lo + hi) // 2
        at = level(mid) == base
        lo = np.where(change & at, mid, lo)
        hi = np.where(change & ~at, mid, hi)
    threshold = np.where(change, hi, 1 << 31)
    check = first[change] + (1 << SRGB8_SHIFT) // 2  # one more value in each bucket with a step
    assert np.array_equal(level(check), np.where(check >= threshold[change], end[change], base[change])), "sRGB table"
    return base, step, threshold


def srgb8_float32(x: np.ndarray) -> np.ndarray:
    """rint(255·srgb_encode(x)) as uint8 for a float32 array, by table (:func:`srgb8_table`):
    bitwise what the float64 formula gives, in two lookups a value."""
    base, step, threshold = srgb8_table()
    bits = np.ascontiguousarray(x, dtype=np.float32).view(np.int32)
    i = np.clip(bits >> SRGB8_SHIFT, 0, base.size - 1)  # negative values and −NaN: bucket 0 (level 0)
    out = base[i] + step[i] * (bits >= threshold[i])
    return out.astype(np.uint8)


def write_png(path: str, beauty: np.ndarray, exposure: float = 0.0) -> None:
    oiio = _oiio()
    img = to_preview(beauty, exposure)
    h, w = img.shape[:2]
    spec = oiio.ImageSpec(w, h, 3, "uint8")
    _write(oiio, path, spec, img)


def write_data_exr(path: str, data: np.ndarray, metadata: dict | None = None) -> None:
    """Write an (H, W, 4) array as 32-bit float RGBA, exactly (ray data, not radiance: no half),
    with ``kerr:*`` header attributes; atomically, as :func:`write_exr`."""
    oiio = _oiio()
    data = np.ascontiguousarray(np.asarray(data, np.float32))
    h, w, c = data.shape
    spec = oiio.ImageSpec(w, h, c, "float")
    spec.attribute("compression", "zip")
    spec.attribute("DateTime", EXR_DATETIME)
    for key, value in (metadata or {}).items():
        spec.attribute(f"kerr:{key}", value if isinstance(value, str) else json.dumps(value, sort_keys=True, default=str))
    _write(oiio, path, spec, data)


TMP_MARK = ".tmp"  # <file>.tmp<pid>-<thread><ext>: a file being written (never read as a result)


def _write(oiio, path: str, spec, data: np.ndarray) -> None:
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    tmp = f"{path}{TMP_MARK}{os.getpid()}-{threading.get_ident()}{os.path.splitext(path)[1]}"
    try:
        out = oiio.ImageOutput.create(tmp)
        if out is None or not out.open(tmp, spec):
            raise OutputError(f"cannot write {path}: {oiio.geterror()}")
        ok = out.write_image(np.ascontiguousarray(data))
        ok = out.close() and ok  # the file's end is written on close: a full disk may fail only there
        if not ok:
            raise OutputError(f"cannot write {path}: {oiio.geterror() or out.geterror() or 'write failed'}")
        os.replace(tmp, path)  # atomic: a failed write never destroys a previous result
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)  # no partial file left behind, whatever failed
        raise


def stale_temporaries(folder: str) -> list[str]:
    """Files of :func:`_write` in ``folder`` left by a process that no longer runs (killed while
    writing): their writer's pid is gone. A live writer's file (another process baking into the
    same folder) is not listed."""
    found = []
    try:
        names = os.listdir(folder)
    except OSError:
        return found
    for name in names:
        head, sep, tail = name.rpartition(TMP_MARK)
        if not sep or not head or "-" not in tail:
            continue
        pid = tail.split("-", 1)[0]
        if pid.isdigit() and not process_alive(int(pid)):
            found.append(os.path.join(folder, name))
    return found


def process_alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (its temporaries are then not stale)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, not ours to signal
        return True
    return True


def default_writers() -> int:
    """Writer threads for a sequence: a 4K frame's compression takes a few hundred milliseconds
    of one core (OpenEXR spreads each file over its own threads too), so a many-core host keeps up
    with the device only with several files in flight; half the cores, at most 4."""
    return max(1, min(4, (os.cpu_count() or 2) // 2))


class ExrWriter:
    """Writes EXRs (:func:`write_exr`, atomic per file) on background threads, overlapped with
    the caller's next frames. At most ``depth`` frames wait beside the ``workers`` being written;
    ``submit`` blocks beyond that, so the memory held stays bounded. A failed write is raised by
    the next ``submit`` or by ``close`` (the files written before it are complete; no partial file
    is left; nothing queued after the failure is written)."""

    def __init__(self, depth: int = 2, workers: int = 1):
        self._queue: queue.Queue = queue.Queue(maxsize=max(1, int(depth)))
        self._error: BaseException | None = None
        self._lock = threading.Lock()
        self.written = 0
        self.seconds = 0.0  # time spent writing, summed over the writer threads
        self._threads = [
            threading.Thread(target=self._run, name=f"kerr-exr-writer-{k}", daemon=True) for k in range(max(1, int(workers)))
        ]  # fmt: skip
        for t in self._threads:
            t.start()

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self._error is not None:
                continue  # drain: after a failure nothing more is written
            t0 = time.perf_counter()
            try:
                write_exr(*item)
                with self._lock:
                    self.written += 1
            except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread by submit/close
                with self._lock:
                    self._error = self._error or exc
            with self._lock:
                self.seconds += time.perf_counter() - t0

    def _raise(self) -> None:
        if self._error is not None:
            exc, self._error = self._error, None
            raise exc

    def submit(self, path: str, beauty: np.ndarray, aovs: dict[str, np.ndarray] | None = None, metadata: dict | None = None) -> None:
        """Queue one file; the arrays must not be changed afterwards (the caller's own copies)."""
        self._raise()
        self._queue.put((path, beauty, aovs, metadata))

    def close(self) -> None:
        """Wait for every queued file; raise the first failure."""
        alive = [t for t in self._threads if t.is_alive()]
        for _ in alive:
            self._queue.put(None)
        for t in alive:
            t.join()
        self._raise()

    def __enter__(self) -> ExrWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_exr_header(path: str) -> dict:
    """``kerr:*`` header attributes of an EXR written by :func:`write_exr` (JSON values decoded)."""
    oiio = _oiio()
    inp = oiio.ImageInput.open(path)
    if inp is None:
        raise OutputError(f"cannot read {path}: {oiio.geterror()}")
    spec = inp.spec()
    inp.close()
    out = {}
    for attr in spec.extra_attribs:
        if attr.name.startswith("kerr:"):
            v = attr.value
            if isinstance(v, str):
                try:
                    v = json.loads(v)
                except ValueError:
                    pass
            out[attr.name[5:]] = v
    return out
