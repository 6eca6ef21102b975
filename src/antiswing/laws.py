"""Control laws as modules of one loop: the generated loops, and controller references.

Every compiled law, built-in or a user's, reaches the sampled loop, the batch path and the
continuous right-hand side in the same way: :func:`loops_for` writes a copy of
:mod:`antiswing.loop` whose ``LAW``, ``LAW_TELEMETRY`` and ``LAW_CERTIFICATE`` are the
law's kernels, imports it and returns the module.  Numba compiles the copy specialised to
the law and caches it on disk, keyed on the copy's file, whose name carries a hash of
everything it depends on (the package's sources, the law's own file and the code of its
kernels): an edit to any of them gives a new file and a fresh compile, never a stale loop.
Nothing lists the laws: a law is a class with kernels, wherever it is defined.

:func:`resolve_controller` turns a reference into a controller class: a built-in name
(``adaptive``), a name registered by an installed package under the entry-point group
``antiswing.controllers``, ``package.module:Class`` or ``path/to/file.py:Class``.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import inspect
import marshal
import os
import sys
import tempfile
import threading
from pathlib import Path

from .errors import InputError, short_repr

#: Entry-point group through which installed packages register controllers.
ENTRY_POINT_GROUP = "antiswing.controllers"

_LOCK = threading.RLock()
#: key -> controller class whose kernels a generated loop module binds.
_REGISTRY: dict[str, type] = {}
#: key -> the generated loop module.
_LOOPS: dict[str, object] = {}
_PACKAGE_HASH: list[str] = []
#: (reference, base folder) -> the class it resolved to, in this process.
_RESOLVED: dict = {}
_FALLBACK_DIR: list[Path] = []

_BEGIN = "# LAW-BINDING-BEGIN"
_END = "# LAW-BINDING-END"


def lookup(key: str) -> type:
    """The controller class registered under ``key`` (used by the generated modules)."""
    return _REGISTRY[key]


def class_key(cls: type) -> str:
    """``module:qualname`` of a controller class (its identity in the registry)."""
    return f"{cls.__module__}:{cls.__qualname__}"


def _package_hash() -> str:
    if not _PACKAGE_HASH:
        from ._jit import _source_hash

        _PACKAGE_HASH.append(_source_hash())
    return _PACKAGE_HASH[0]


def _code_bytes(func) -> bytes:
    code = getattr(getattr(func, "py_func", func), "__code__", None)
    return marshal.dumps(code) if code is not None else repr(func).encode()


def _law_hash(cls: type) -> str:
    h = hashlib.sha256(_package_hash().encode())
    h.update(class_key(cls).encode())
    for klass in cls.__mro__:
        if klass.__module__.startswith("antiswing.") or klass is object:
            continue
        try:
            path = inspect.getsourcefile(klass)
        except TypeError:
            path = None
        if path and os.path.isfile(path):
            h.update(Path(path).read_bytes())
    for func in cls.law_functions():
        h.update(_code_bytes(func))
    return h.hexdigest()[:16]


def _loops_dir() -> Path:
    import numba

    base = numba.config.CACHE_DIR or os.environ.get("NUMBA_CACHE_DIR")
    if base:
        folder = Path(base) / "antiswing-loops"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            if os.access(folder, os.W_OK):
                return folder
        except OSError:
            pass
    if not _FALLBACK_DIR:  # not writable: this process's own folder (no cache across runs)
        _FALLBACK_DIR.append(Path(tempfile.mkdtemp(prefix="antiswing-loops-")))
    return _FALLBACK_DIR[0]


def _write_once(path: Path, text: str) -> None:
    """Write ``path`` unless it exists with this text; atomic (a concurrent writer of the
    same file wins or loses whole, and the file's time stamp, numba's cache key, does not
    change under a process that already compiled it)."""
    try:
        if path.read_text() == text:
            return
    except OSError:
        pass
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        try:
            os.link(tmp, path)  # fails if another process wrote it first: keep theirs
        except FileExistsError:
            if path.read_text() != text:
                os.replace(tmp, path)
                tmp = None
        except OSError:
            os.replace(tmp, path)
            tmp = None
    finally:
        if tmp is not None and os.path.exists(tmp):
            os.unlink(tmp)


#: Loop templates :func:`loops_for` can specialise: the one sampled loop of both plants
#: (:mod:`antiswing.loop`: :func:`~antiswing.loop.run_crane`, the fixed rope's wrapper
#: ``run_sampled``, the batches and the continuous right sides) and the lane-parallel batch
#: (:mod:`antiswing.lanes`).
LOOP_SOURCES = ("loop.py", "lanes.py")


def _loop_source(source: str = "loop.py") -> str:
    return (Path(__file__).resolve().parent / source).read_text()


def loops_for(cls: type, source: str = "loop.py"):
    """The loop module (``run_crane``, ``run_sampled``, the batches ``run_sampled_batch``,
    ``run_hoist_batch``, ``run_hoist_batch_digital``, the continuous ``closed_loop_rhs``,
    ``hoist_closed_loop_rhs`` and their row kernels) specialised to the compiled law
    ``cls``.

    ``source`` names the template (:data:`LOOP_SOURCES`): ``"lanes.py"`` gives the
    lane-parallel batch for the same law."""
    if source not in LOOP_SOURCES:
        raise ValueError(f"loops_for(source={source!r}): one of {LOOP_SOURCES}")
    key = class_key(cls)
    # the fixed-rope loop keeps its key and file name (so its on-disk cache is unchanged)
    loop_key = key if source == "loop.py" else f"{key}@{source}"
    with _LOCK:
        mod = _LOOPS.get(loop_key)
        if mod is not None and _REGISTRY.get(key) is cls:
            return mod
        _REGISTRY[key] = cls
        digest = _law_hash(cls)
        slug = "".join(ch if ch.isalnum() else "_" for ch in key)[-60:]
        stem = "loop" if source == "loop.py" else source.removesuffix(".py")
        name = f"antiswing_{stem}_{slug}_{digest}"
        src = _loop_source(source)
        i, j = src.index(_BEGIN), src.index(_END) + len(_END)
        binding = cls.loop_binding(key)
        text = (f"# generated by antiswing.laws from antiswing/{source} for {key}; "
                f"do not edit\n" + src[:i] + binding + src[j:])
        path = _loops_dir() / f"{name}.py"
        _write_once(path, text)
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        _LOOPS[loop_key] = mod
        return mod


# --------------------------------------------------------------------------- references

def _load_file_module(path: Path, ref: str):
    resolved = path.resolve()
    name = "antiswing_user_" + hashlib.sha256(str(resolved).encode()).hexdigest()[:12]
    mod = sys.modules.get(name)
    if mod is not None:
        return mod
    spec = importlib.util.spec_from_file_location(name, resolved)
    if spec is None or spec.loader is None:
        raise InputError(f"controller {short_repr(ref)}: {short_repr(str(path))} is not a "
                         "Python file")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except Exception as exc:  # noqa: BLE001 - the user's module: report it in one line
        del sys.modules[name]
        raise InputError(f"controller {short_repr(ref)}: importing {short_repr(str(path))} "
                         f"failed: {type(exc).__name__}: {short_repr(str(exc))}") from None
    return mod


@functools.lru_cache(maxsize=1)
def _entry_points() -> dict:
    """The installed controllers (scanned once per process: a scan reads every
    distribution's metadata, ~10 ms, and a campaign resolves its controllers per sample)."""
    from importlib.metadata import entry_points

    try:
        return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}
    except Exception:  # noqa: BLE001 - a broken distribution must not break the built-ins
        return {}


def known_names() -> tuple[str, ...]:
    """Controller names: the built-ins, the baselines and open loop (which a scenario
    builds), then those of installed entry points."""
    from .controllers import CONTROLLERS

    builtin = (*CONTROLLERS, "shaper", "mpc", "nmpc", "planner", "open-loop", "operator")
    return (*builtin, *sorted(n for n in _entry_points() if n not in builtin))


def resolve_controller(ref, base_dir: Path | None = None) -> type:
    """The controller class a reference names.

    Parameters
    ----------
    ref : str or type
        A built-in name (``"adaptive"``), an entry-point name of the group
        ``antiswing.controllers``, ``"package.module:Class"`` or
        ``"path/to/file.py:Class"`` (a relative path is taken from ``base_dir``, default
        the current folder); a :class:`~antiswing.controllers.base.Controller` subclass
        passes through.
    base_dir : Path, optional
        Folder of relative file references (a scenario's own folder for its
        ``controller.kind``).

    Raises
    ------
    InputError
        One line naming the reference and what is wrong: no such file, module or class,
        not a controller, or a compiled law that does not compile.
    """
    from .controllers import CONTROLLERS
    from .controllers.base import Controller

    if isinstance(ref, str):
        hit = _RESOLVED.get((ref, base_dir))
        if hit is not None:  # a campaign resolves its controllers once per sample
            return hit
    cls = _resolve(ref, base_dir, CONTROLLERS, Controller)
    if isinstance(ref, str):
        _RESOLVED[(ref, base_dir)] = cls
    return cls


def _resolve(ref, base_dir, CONTROLLERS, Controller):
    if isinstance(ref, type):
        cls = ref
        label = cls.__qualname__
    else:
        if not isinstance(ref, str) or not ref.strip():
            raise InputError(f"controller {short_repr(ref)}: must be a name "
                             f"({', '.join(known_names())}), package.module:Class or "
                             "FILE.py:Class")
        ref = ref.strip()
        label = ref
        if ref in CONTROLLERS:
            return CONTROLLERS[ref]
        if ":" not in ref:
            eps = _entry_points()
            if ref in eps:
                try:
                    cls = eps[ref].load()
                except Exception as exc:  # noqa: BLE001 - an installed package's error
                    raise InputError(f"controller {short_repr(ref)}: loading its entry point "
                                     f"{short_repr(eps[ref].value)} failed: "
                                     f"{type(exc).__name__}: {short_repr(str(exc))}") from None
            else:
                raise InputError(f"controller {short_repr(ref)}: not a known controller (one "
                                 f"of {', '.join(known_names())}; or package.module:Class, "
                                 "FILE.py:Class)")
        else:
            target, _, attr = ref.rpartition(":")
            if not target or not attr:
                raise InputError(f"controller {short_repr(ref)}: expected package.module:Class "
                                 "or FILE.py:Class")
            if target.endswith(".py") or os.sep in target or "/" in target:
                path = Path(target)
                if not path.is_absolute():
                    path = (base_dir or Path.cwd()) / path
                if not path.is_file():
                    raise InputError(f"controller {short_repr(ref)}: no such file "
                                     f"{short_repr(str(path))}")
                mod = _load_file_module(path, ref)
            else:
                try:
                    mod = importlib.import_module(target)
                except Exception as exc:  # noqa: BLE001 - the user's module: one line
                    raise InputError(f"controller {short_repr(ref)}: cannot import "
                                     f"{short_repr(target)}: {type(exc).__name__}: "
                                     f"{short_repr(str(exc))}") from None
            cls = mod
            for part in attr.split("."):
                cls = getattr(cls, part, None)
                if cls is None:
                    raise InputError(f"controller {short_repr(ref)}: {short_repr(target)} "
                                     f"has no {short_repr(attr)}")
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise InputError(f"controller {short_repr(label)}: {short_repr(cls)} is not a "
                         "controller (a subclass of antiswing.Controller or "
                         "antiswing.CompiledController)")
    check = getattr(cls, "check_compiles", None)
    if check is not None:
        check()
    return cls
