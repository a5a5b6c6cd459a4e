"""Where compiled kernels are cached, and the options every kernel compiles with.

Numba caches machine code next to the sources by default, which fails in a
read-only install and, worse, does not notice edits of a module that a
cached kernel inlined. So the cache lives in a folder named after a hash of
all of imptune's kernel sources, under ``$IMPTUNE_CACHE_DIR``, else
``$XDG_CACHE_HOME/imptune`` (``~/.cache/imptune``), else the system's
temporary folder; when none is writable, kernels compile uncached (with a
notice). A user's own ``NUMBA_CACHE_DIR`` is used as the first root (with the
same hash-named folder inside). This module must be imported before any
module that defines a kernel.

Inside that folder each module's kernels sit under the module's path in the
package (``sim/``, ``robot/``), not under a hash of where the package is
installed (Numba's own layout), so a cache compiled when the wheel was built
is valid wherever the wheel is installed: an install ships one
(``imptune/_prebuilt``, written by :mod:`imptune.infra.prebuild`), and it is copied
into the cache folder at import, a function at a time where the folder has
none of its files (``IMPTUNE_PREBUILT=0`` turns that off). Numba still checks each entry
against this CPU, Numba's version and the function's bytecode, and compiles
what does not match.
"""

from __future__ import annotations

import copy
import functools
import glob
import hashlib
import io
import os
import pickle
import re
import shutil
import sys
import tempfile
import threading
import time
import types as types_module
import uuid
from pathlib import Path

import numba
import numba.core.ir
from numba.core import caching, types
from numba.extending import intrinsic


def _vector_bits() -> int:
    """Let the compiler use 512-bit vectors where the CPU has AVX-512; 512, or 256 where
    LLVM's own choice stands (256-bit or narrower, whatever the CPU has).

    LLVM prefers 256-bit vectors on AVX-512 CPUs by default (some throttle their
    clock on 512-bit code). The kernel's lane loop is dense arithmetic, and on this
    project's machines 8 rollouts per instruction run 7-20 % faster than 4
    (docs/performance.md); the numbers are bit for bit the same (each lane's
    arithmetic does not depend on the width; Numba's vector maths library, SVML,
    is not used here). ``IMPTUNE_VECTOR_BITS=256`` keeps LLVM's default. So does
    any CPU choice of the user's own (``NUMBA_CPU_NAME``, ``NUMBA_CPU_FEATURES``,
    even empty, or ``NUMBA_ENABLE_AVX=0``, which Numba also applies on CPUs whose
    AVX it distrusts). The setting is Numba's, so it holds for the process: it
    only takes effect if imptune is imported before anything else defines a Numba
    function, and then applies to other compiled code in the process too (a
    vector-width preference, nothing that changes results).
    """
    asked = os.environ.get("IMPTUNE_VECTOR_BITS", "512").strip()
    if asked not in ("256", "512"):
        print(f"imptune: IMPTUNE_VECTOR_BITS={asked!r} is not 256 or 512; using 512 where "
              "the CPU has AVX-512", file=sys.stderr)  # fmt: skip
        asked = "512"
    config = numba.config
    users_own = (
        "NUMBA_CPU_FEATURES" in os.environ
        or config.CPU_FEATURES is not None
        or config.CPU_NAME is not None
        or not config.ENABLE_AVX
    )
    if asked == "256" or users_own:
        return 256
    from numba.core import registry

    if "_toplevel_target_context" in vars(registry.cpu_target):
        return 256  # Numba's code generator exists already: too late to change it
    from numba.core.codegen import get_host_cpu_features

    features = get_host_cpu_features()  # Numba's own view ("" where LLVM cannot tell)
    if "+avx512f" not in features.split(","):
        return 256
    config.CPU_FEATURES = features + ",-prefer-256-bit"
    return 512


#: 512 where the kernels are compiled for 512-bit vectors, 256 where LLVM's default
#: stands (see _vector_bits)
VECTOR_BITS = _vector_bits()

#: the imptune package's folder (this module sits in its ``infra/``)
_PACKAGE = Path(__file__).resolve().parent.parent
#: a line that marks a module whose values (not code) the kernels compile in as constants
KERNEL_CONSTANTS_MARK = "# imptune: kernel constants"
# a decorator or the mark at the start of a line (not a module's first: its docstring is);
# anchored on the newline, which the regex engine finds fast (a fifth of ``^``'s time)
_KERNEL_SOURCE = re.compile(
    rb"\n[ \t]*@(?:numba\.)?(?:njit|jit|overload|intrinsic|register_jitable)\b|\n"
    + re.escape(KERNEL_CONSTANTS_MARK.encode())
)


def _kernel_sources(package: Path) -> tuple[str, ...]:
    """The package's modules (paths in it, sorted) that define a compiled function or carry
    :data:`KERNEL_CONSTANTS_MARK`: a kernel compiled from one holds code or values of the
    others (inlined functions, constants), which Numba's cache does not check.

    tests/test_kernel_sources.py reads the compiled functions' sources to hold this to
    every module whose code or values they use."""
    found = []
    for path in sorted(package.rglob("*.py")):
        try:
            if _KERNEL_SOURCE.search(path.read_bytes()):
                found.append(path.relative_to(package).as_posix())
        except OSError:  # pragma: no cover - an unreadable install: not hashed
            continue
    return tuple(found)


#: modules whose compiled code or values a cached kernel holds (a change of any
#: invalidates the cache)
KERNEL_SOURCES = _kernel_sources(_PACKAGE)


def _sources_hash() -> str:
    import llvmlite
    import numpy

    # the compiler's versions too: Numba's code generation branches on numpy's version,
    # and a prebuilt cache (imptune.infra.prebuild) must not be used under another one
    numpy_minor = ".".join(numpy.__version__.split(".")[:2])
    h = hashlib.sha1(f"{numba.__version__} {llvmlite.__version__} {numpy_minor}".encode())
    for rel in KERNEL_SOURCES:
        try:
            h.update((_PACKAGE / rel).read_bytes())
        except OSError:
            h.update(rel.encode())
    return h.hexdigest()[:16]


def _writable(path: Path) -> bool:
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def _cache_dir() -> Path | None:
    roots = []
    if os.environ.get("NUMBA_CACHE_DIR"):  # the user's choice of root comes first
        roots.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    if os.environ.get("IMPTUNE_CACHE_DIR"):
        roots.append(Path(os.environ["IMPTUNE_CACHE_DIR"]))
    xdg = os.environ.get("XDG_CACHE_HOME")
    roots.append(Path(xdg) / "imptune" if xdg else Path.home() / ".cache" / "imptune")
    roots.append(Path(tempfile.gettempdir()) / f"imptune-cache-{os.getuid()}")
    key = _sources_hash()
    for root in roots:
        if _writable(root / key):
            return root / key
    return None


class _PackageCacheLocator(caching._CacheLocator):
    """Numba's cache locator for imptune's own modules: ``CACHE_DIR/<module's folder>``.

    The path inside the cache folder is the module's path in the package, so a
    cache folder can be moved with the package (the prebuilt kernels of an
    install). The source stamp is a hash of the module's bytes, not its time
    stamp, which an install rewrites. Other code's kernels keep Numba's locators.
    """

    def __init__(self, py_func: object, py_file: str, folder: Path) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = str(folder)

    @classmethod
    def from_function(cls, py_func: object, py_file: str) -> _PackageCacheLocator | None:
        if CACHE_DIR is None or not os.path.isfile(py_file):  # a zip or frozen app: Numba's
            return None
        try:
            rel = Path(py_file).resolve().relative_to(_PACKAGE)
        except (OSError, ValueError):
            return None  # not one of imptune's modules
        self = cls(py_func, py_file, CACHE_DIR.joinpath(*rel.parent.parts))
        try:
            self.ensure_cache_path()
        except OSError:
            return None
        return self

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self) -> str:
        st = os.stat(self._py_file)
        return _file_hash(self._py_file, st.st_mtime_ns, st.st_size)

    def get_disambiguator(self) -> str:
        return str(self._lineno)


@functools.cache
def _file_hash(path: str, mtime_ns: int, size: int) -> str:
    # keyed on the time stamp and size too, so a module edited in a running process
    # (a reload) is hashed again; the stamp itself is the hash
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


_LOCATOR = f"{__name__}._PackageCacheLocator"


def _use_package_locator() -> bool:
    """Put imptune's locator first in Numba's list; False where Numba has no such list."""
    users_list = getattr(numba.config, "CACHE_LOCATOR_CLASSES", None)
    # NUMBA_CACHE_LOCATOR_CLASSES replaces Numba's list: ours goes first in it. (Numba
    # re-reads its settings when a NUMBA_* variable changes in a running process; kernels
    # defined after that use the user's list alone, as the vector width falls back to
    # LLVM's default: slower or recompiled, never wrong.)
    if users_list:
        if _LOCATOR not in users_list.split(","):
            numba.config.CACHE_LOCATOR_CLASSES = f"{_LOCATOR},{users_list}"
        return True
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    classes = getattr(impl, "_locator_classes", None)
    if not isinstance(classes, list):
        return False
    if _PackageCacheLocator not in classes:
        classes.insert(0, _PackageCacheLocator)
    return True


#: the kernels an install ships, compiled when its wheel was built (imptune.infra.prebuild)
PREBUILT_DIR = _PACKAGE / "_prebuilt"


def _seed_from_prebuilt(cache: Path) -> int:
    """Copy the install's prebuilt kernels for these sources into ``cache``; files copied.

    A function's index (``.nbi``) and its data files (``.N.nbc``) go as one: only
    where the cache folder has none of them (it may hold more entries than the
    shipped one: another CPU's, another vector width's, and Numba does not check
    that a data file belongs to its index), data first and index last. Each file
    is written under a temporary name and linked into place without replacing
    what another process wrote meanwhile, so a process loading the cache never
    reads half a file.
    """
    shipped = PREBUILT_DIR / cache.name
    if os.environ.get("IMPTUNE_PREBUILT", "1").strip() == "0" or not shipped.is_dir():
        return 0
    try:
        if shipped.resolve() == cache.resolve():
            return 0
        copied = 0
        for index in sorted(shipped.rglob("*.nbi")):
            base = glob.escape(index.name[: -len(".nbi")])  # "<module>.<name>-<line>.py311"
            folder = cache / index.parent.relative_to(shipped)
            if (folder / index.name).exists() or any(folder.glob(f"{base}.*.nbc")):
                continue
            data = sorted(index.parent.glob(f"{base}.*.nbc"))
            folder.mkdir(parents=True, exist_ok=True)
            for src in [*data, index]:
                if not _copy_new(src, folder / src.name):
                    break  # another process is writing this function's cache: its own
                copied += 1
        return copied
    except OSError as exc:  # a full disk, say: the kernels compile as without a prebuilt cache
        print(f"imptune: could not copy the prebuilt kernels into {cache}: {exc}",
              file=sys.stderr)  # fmt: skip
        return 0


def _copy_new(src: Path, dest: Path) -> bool:
    """Copy ``src`` to ``dest`` unless ``dest`` exists (also if it appears meanwhile, where
    the file system has hard links; without them, a file that appears between the check
    and the rename is replaced)."""
    tmp = dest.with_name(f"{dest.name}.{uuid.uuid4().hex[:16]}.tmp")
    try:
        shutil.copyfile(src, tmp)  # a full disk raises, to the caller, with tmp removed
        try:
            os.link(tmp, dest)  # fails if dest exists: never replaces another process's file
        except FileExistsError:
            return False
        except OSError:  # no hard links on this file system
            if dest.exists():
                return False
            os.replace(tmp, dest)
        return True
    finally:
        tmp.unlink(missing_ok=True)


#: what ends each index and data file imptune writes: a mark, then the SHA-256 of the rest
_SEAL = b"\n#imptune-sha256:"
_SEAL_SIZE = len(_SEAL) + 32
_reported: set[str] = set()


def _sealed(data: bytes) -> bytes:
    # pickle ignores bytes past its STOP: Numba's own loader still reads a sealed file
    return data + _SEAL + hashlib.sha256(data).digest()


def _unsealed(blob: bytes) -> bytes | None:
    """The content of a sealed file; None for one truncated, changed or never sealed."""
    if len(blob) < _SEAL_SIZE or blob[-_SEAL_SIZE:-32] != _SEAL:
        return None
    body = blob[:-_SEAL_SIZE]
    return body if hashlib.sha256(body).digest() == blob[-32:] else None


def _report_damage(path: str, why: str) -> None:
    if path in _reported:
        return
    _reported.add(path)
    print(f"imptune: the kernel cache file {path} is damaged ({why}); its kernel is "
          "compiled again and the file replaced", file=sys.stderr)  # fmt: skip


def _seal_cache_files() -> None:
    """Index and data files of imptune's cache carry a checksum; a damaged one recompiles.

    Numba unpickles its cache files unchecked: a truncated or garbled index
    raises (``UnpicklingError``, ``EOFError``) in every later process, and a
    data file changed inside its machine code could load and run. Files under
    :data:`CACHE_DIR` are written sealed (:func:`_sealed`) and read only when
    their checksum holds; otherwise the damage is reported once and the entry
    counts as absent, so the kernel compiles and its files are written anew.
    Other code's Numba caches are left to Numba.
    """
    cls = caching.IndexDataCacheFile
    if getattr(cls, "_imptune_sealed", False):
        return
    needed = ("_load_index", "_save_index", "_load_data", "_save_data", "_dump")
    if not all(hasattr(cls, name) for name in needed):  # pragma: no cover - another Numba
        return
    load_index, save_index = cls._load_index, cls._save_index
    load_data, save_data = cls._load_data, cls._save_data

    def ours(self) -> bool:
        root = None if CACHE_DIR is None else str(CACHE_DIR)
        path = str(getattr(self, "_cache_path", ""))
        return root is not None and (path == root or path.startswith(root + os.sep))

    def _load_index_sealed(self):
        if not ours(self):
            return load_index(self)
        try:
            with open(self._index_path, "rb") as f:
                blob = f.read()
        except FileNotFoundError:
            return {}
        body = _unsealed(blob)
        if body is None:
            _report_damage(self._index_path, "its checksum does not match: truncated or changed")
            return {}
        try:
            stream = io.BytesIO(body)
            version = pickle.load(stream)
            if version != self._version:
                return {}
            stamp, overloads = pickle.loads(stream.read())
        except Exception as exc:  # sealed, yet not Numba's index: a file of another kind
            _report_damage(self._index_path, f"{type(exc).__name__}")
            return {}
        return overloads if stamp == self._source_stamp else {}

    def _save_index_sealed(self, overloads):
        if not ours(self):
            return save_index(self, overloads)
        data = pickle.dumps(self._version, protocol=-1) + self._dump(
            (self._source_stamp, overloads)
        )
        with self._open_for_write(self._index_path) as f:
            f.write(_sealed(data))

    def _load_data_sealed(self, name):
        if not ours(self):
            return load_data(self, name)
        path = self._data_path(name)
        with open(path, "rb") as f:  # a missing file: OSError, which Numba takes as absent
            blob = f.read()
        body = _unsealed(blob)
        if body is None:
            _report_damage(path, "its checksum does not match: truncated or changed")
            raise OSError(f"damaged cache file {path}")
        try:
            return pickle.loads(body)
        except Exception as exc:
            _report_damage(path, f"{type(exc).__name__}")
            raise OSError(f"damaged cache file {path}") from None

    def _save_data_sealed(self, name, data):
        if not ours(self):
            return save_data(self, name, data)
        with self._open_for_write(self._data_path(name)) as f:
            f.write(_sealed(self._dump(data)))

    cls._load_index = _load_index_sealed
    cls._save_index = _save_index_sealed
    cls._load_data = _load_data_sealed
    cls._save_data = _save_data_sealed
    cls._imptune_sealed = True


CACHE_DIR = _cache_dir()
_seal_cache_files()
if CACHE_DIR is not None:
    if not _use_package_locator():  # pragma: no cover - a Numba without the locator list
        numba.config.CACHE_DIR = str(CACHE_DIR)
    _seed_from_prebuilt(CACHE_DIR)
else:  # pragma: no cover - needs an unwritable home and temp
    print(
        "imptune: no writable cache folder (set IMPTUNE_CACHE_DIR); kernels compile "
        "in every process",
        file=sys.stderr,
    )

#: Options of every compiled kernel. No fastmath: divergence detection relies on
#: NaN and inf propagating; only contraction to fused multiply-add is allowed.
JIT = {
    "cache": CACHE_DIR is not None,
    "nogil": True,
    "error_model": "numpy",
    "fastmath": {"contract"},
}
#: The same, for the small functions the kernels inline (Numba copies their IR into
#: the caller, so the compiler sees one function and can vectorise the loop over lanes).
INLINE = {**JIT, "inline": "always"}


@intrinsic
def as_constant(typingctx, value):
    """A literal-typed argument's value as a machine-code constant.

    ``numba.literally`` specialises a function's *types* to an argument's
    value, but the argument still arrives at run time; bound to this, the
    optimiser sees the number itself, so branches on it fold and loops over it
    unroll before vectorisation.
    """
    if not isinstance(value, types.Literal):
        return None
    ty = value.literal_type

    def codegen(context, builder, signature, args):
        return context.get_constant(ty, value.literal_value)

    return ty(value), codegen


@intrinsic
def pick(typingctx, condition, if_true, if_false):
    """``if_true if condition else if_false`` for floats, as one select instruction.

    Numba writes a conditional expression as a branch, and LLVM sinks whatever
    only one arm uses into that arm; in a lane loop such a value's loads then sit
    under a condition, which takes masked loads or gathers, and LLVM's cost model
    for most AVX2 CPUs (Zen, Haswell) keeps the whole loop scalar rather than pay
    for them. A select has no arms: both values are computed, one is kept, and
    the result is bit for bit the conditional expression's.
    """
    if not isinstance(condition, types.Boolean):
        return None
    if not (isinstance(if_true, types.Float) and isinstance(if_false, types.Float)):
        return None

    def codegen(context, builder, signature, args):
        c, a, b = args
        a = context.cast(builder, a, signature.args[1], types.float64)
        b = context.cast(builder, b, signature.args[2], types.float64)
        return builder.select(c, a, b)

    return types.float64(condition, if_true, if_false), codegen


#: what the intrinsics above are as plain Python (for :func:`python_twin`)
_PYTHON_INTRINSICS = {
    id(as_constant): lambda value: value,
    id(pick): lambda condition, if_true, if_false: if_true if condition else if_false,
}
_twins: dict[int, object] = {}


def python_twin(function: object) -> object:
    """A compiled scalar function run as plain Python, the functions it calls included.

    ``dispatcher.py_func`` is the Python source, but what it calls still goes
    through Numba's dispatchers (a compile per argument type and tens of
    microseconds a call) or intrinsics (not callable from Python). The twin is
    the same code object with a copy of its module's globals in which each
    dispatcher is its own twin and each intrinsic its Python meaning. Both
    compute in IEEE double, operation for operation; the compiled code may fuse
    a multiply and an add (``JIT``'s one fastmath flag, ``contract``), the twin
    rounds each, so they agree to rounding, not bit for bit. The NumPy
    reference and the MuJoCo loop run each control law's step this way: the
    law is written once (imptune.controllers).
    """
    from numba.core.registry import CPUDispatcher

    key = id(function)
    if key in _twins:
        return _twins[key]
    if not isinstance(function, CPUDispatcher):
        raise TypeError(f"python_twin: {function!r} is not a compiled function")
    py = function.py_func
    scope = dict(py.__globals__)
    twin = types_module.FunctionType(
        py.__code__, scope, py.__name__, py.__defaults__, py.__closure__
    )
    _twins[key] = twin
    for name, value in py.__globals__.items():
        if name in py.__code__.co_names:
            if isinstance(value, CPUDispatcher):
                scope[name] = python_twin(value)
            elif id(value) in _PYTHON_INTRINSICS:
                scope[name] = _PYTHON_INTRINSICS[id(value)]
    return twin


_announced: set[tuple[str, object]] = set()


def announce_compile(
    dispatcher: object, what: str, seconds: float, signature: tuple | None = None
) -> bool:
    """Say so, once, before ``dispatcher`` compiles because no cached machine code exists.

    A first run otherwise waits in silence while Numba compiles; later
    processes load the cache and print nothing. With ``signature`` (the one
    about to be compiled), the cache's index is asked for that signature on
    this CPU; without it, for any entry of this CPU. An index copied from an
    install built on another CPU, or for another vector width, holds none.
    Returns whether it announced a compile.
    """
    name = getattr(dispatcher, "__qualname__", str(dispatcher))
    if (name, signature) in _announced:
        return False
    _announced.add((name, signature))
    if signature is None and getattr(dispatcher, "signatures", None):
        return False  # compiled in this process already
    if CACHE_DIR is not None and _cached(dispatcher, signature):
        return False
    where = f"cached in {CACHE_DIR}" if CACHE_DIR is not None else "not cached"
    # a line of its own: a progress bar drawn on stderr must not swallow it
    sys.stderr.write(
        f"\nimptune: compiling {what} for the first run, about {seconds:.0f} s; {where}\n"
    )
    sys.stderr.flush()
    return True


class compiling:  # lower case: a context manager, named like contextlib's
    """``with compiling(dispatcher, what, seconds, signature): <the compile>``.

    Announces the compile (:func:`announce_compile`); while it runs, an elapsed
    counter ticks on its own line when stderr is a terminal (so a long compile
    never looks hung), and its time is said when it ends. Nothing is printed
    when the machine code is cached.
    """

    def __init__(
        self, dispatcher: object, what: str, seconds: float, signature: tuple | None = None
    ) -> None:
        self.args = (dispatcher, what, seconds, signature)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._t0 = 0.0

    def _tick(self) -> None:
        _, what, seconds, _ = self.args
        while not self._stop.wait(1.0):
            elapsed = time.perf_counter() - self._t0
            sys.stderr.write(f"\r  compiling {what}: {elapsed:4.0f} s (about {seconds:.0f} s)")
            sys.stderr.flush()

    def __enter__(self) -> compiling:
        self._t0 = time.perf_counter()
        if announce_compile(*self.args):
            self._thread = threading.Thread(target=self._tick, daemon=True)
            if sys.stderr.isatty():
                self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._thread is None:
            return
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
            sys.stderr.write("\r")
        elapsed = time.perf_counter() - self._t0
        sys.stderr.write(f"imptune: compiled {self.args[1]} in {elapsed:.0f} s\n")
        sys.stderr.flush()


def _cached(dispatcher: object, signature: tuple | None) -> bool:
    """Whether Numba's cache index of ``dispatcher`` holds ``signature`` (any, if None) for
    this CPU; where Numba's internals differ, whether the index file exists."""
    name = getattr(dispatcher, "__qualname__", str(dispatcher))
    try:
        cache = dispatcher._cache
        codegen = dispatcher.targetctx.codegen()
        entries = cache._cache_file._load_index()
        if signature is not None:
            return cache._index_key(signature, codegen) in entries
        magic = codegen.magic_tuple()
        return any(key[1] == magic for key in entries)
    except Exception:  # a Numba whose cache is laid out otherwise
        return CACHE_DIR is not None and any(CACHE_DIR.rglob(f"*.{name}-*.nbi"))


class _OneScopeCopy:
    """``copy`` for Numba's inliner: one memo per IR copied, not one per block.

    Numba (0.59 to 0.62 at least) copies a callee's IR block by block with a
    fresh memo each time, so the function's whole scope (every variable) is
    copied once per block: the cost grows as blocks times variables, and our
    kernels, made of inlined functions, spent a third of their first compile
    there (numba/numba#8989, #9204; numba-cuda#688 measured the same). Here
    the blocks of one IR share a memo, so the scope is copied once; the copy
    is the same IR (the blocks shared one scope before copying, they share
    one copy of it now). Anything else is passed to :func:`copy.deepcopy`.
    """

    copy = staticmethod(copy.copy)

    def __init__(self) -> None:
        self._scope: object = None
        self._memo: dict = {}
        self._seen: set[int] = set()

    def deepcopy(self, x: object, memo: dict | None = None) -> object:
        if memo is not None or not isinstance(x, numba.core.ir.Block):
            return copy.deepcopy(x, memo)
        # a block of another scope, or one already copied, starts a new IR copy
        if x.scope is not self._scope or id(x) in self._seen:
            self._scope, self._memo, self._seen = x.scope, {}, set()
        self._seen.add(id(x))
        return copy.deepcopy(x, self._memo)


def _share_scope_copies() -> None:
    from numba.core import inline_closurecall

    # only where the inliner uses the module as we know it (else: slower, not wrong)
    if getattr(inline_closurecall, "copy", None) is copy:
        inline_closurecall.copy = _OneScopeCopy()


def _type_inline_overloads_once() -> None:
    """Type each of imptune's always-inlined ``@overload`` implementations once per argument types.

    Numba's type inference asks a call's template again on every round of its
    fixed point, and for an always-inlined overload each answer compiles the
    implementation's IR and types it anew (with the same arguments: measured,
    three times per call in our kernel, a fifth of its first compile). The
    answer is the same each time and the inliner keeps what it needs on the
    template's class, so the signature is kept and returned.
    """
    from numba.core.typing import templates

    cls = getattr(templates, "_OverloadFunctionTemplate", None)
    generic = getattr(cls, "generic", None)
    if generic is None or getattr(generic, "_imptune_once", False):
        return
    answers: dict[tuple, object] = {}

    def once(self, args, kws):
        func = getattr(self, "_overload_func", None)
        inline = getattr(self, "_inline", None)
        ours = (getattr(func, "__module__", None) or "").startswith("imptune.")
        if not (ours and inline is not None and inline.is_always_inline):
            return generic(self, args, kws)
        key = (type(self), tuple(args), tuple(sorted(kws.items())))
        if key not in answers:
            answers[key] = generic(self, args, kws)
        return answers[key]

    once._imptune_once = True
    cls.generic = once


_share_scope_copies()
_type_inline_overloads_once()
