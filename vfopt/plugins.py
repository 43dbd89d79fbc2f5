"""Solvers, controllers and hand backends from other packages, found by entry points.

A distribution extends vfopt by naming, in its ``pyproject.toml``, a zero-argument callable
that returns one spec or a list of them (docs/extending.md)::

    [project.entry-points."vfopt.solvers"]
    my-planners = "my_package.planners:solver_specs"     # -> SolverSpec | list[SolverSpec]

    [project.entry-points."vfopt.controllers"]           # -> ControllerSpec | list[...]
    [project.entry-points."vfopt.backends"]              # -> BackendSpec | list[...]

A :class:`Catalog` holds the package's own specs of one kind and, on first use, the specs
of its :class:`Group`: each process (a bench worker too) discovers them once, the first
time it looks up a name that is not built in (or lists the names). Failure is contained,
the way pytest treats its plugins' metadata: an entry point that fails to import, raises, or returns something else is
skipped with one warning (logged) naming its distribution and the error; a spec whose
name is already taken (by a built-in, or by an earlier plugin) is refused with a warning
saying by whom; the rest keep working.
"""

from __future__ import annotations

import enum
import logging
import re
import threading
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, Protocol, TypeVar

from vfopt.errors import UnknownNameError
from vfopt.planning.specs import suggest

if TYPE_CHECKING:
    from importlib import metadata

log = logging.getLogger(__name__)

BUILTIN = "vfopt"
"""The origin of the package's own specs."""
REGISTERED_IN_CODE = "this program"
"""The origin of a spec added with :meth:`Catalog.register` by the program itself."""
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")
"""What a name must look like: one command-line word (``--solvers a,b:key=value`` splits on , and :)."""


class Group(enum.Enum):
    """The entry-point groups vfopt reads, and what each callable must return."""

    SOLVERS = "vfopt.solvers"
    CONTROLLERS = "vfopt.controllers"
    BACKENDS = "vfopt.backends"


class Named(Protocol):
    @property
    def name(self) -> str: ...


T = TypeVar("T", bound=Named)


@dataclass(frozen=True, slots=True)
class Entry(Generic[T]):
    """A spec and where it comes from (``"vfopt"``, or the name of the distribution)."""

    spec: T
    origin: str


EntryPoints = Callable[[Group], Iterable["metadata.EntryPoint"]]


def installed_entry_points(group: Group) -> tuple[metadata.EntryPoint, ...]:
    """The entry points of ``group`` in the installed distributions (importlib.metadata)."""
    from importlib import metadata  # here: importing it costs more than most vfopt commands need

    return tuple(metadata.entry_points(group=group.value))


def distribution_of(entry_point: metadata.EntryPoint) -> str:
    """``"name version"`` of the distribution declaring ``entry_point`` (or its module, if unknown)."""
    dist = getattr(entry_point, "dist", None)
    if dist is None:
        return entry_point.value.partition(":")[0]
    return f"{dist.metadata['Name']} {dist.version}"


def load_entry_point(entry_point: metadata.EntryPoint, spec_type: type[T]) -> list[T]:
    """The specs an entry point's callable returns; raises ``TypeError`` for anything else.

    Import errors and the callable's own exceptions propagate: the caller contains them.
    """
    target = entry_point.load()
    if not callable(target):
        raise TypeError(f"expected a zero-argument callable, found {_described(target)}")
    value = target()
    specs = list(value) if isinstance(value, list | tuple) else [value]
    for spec in specs:
        if not isinstance(spec, spec_type):
            raise TypeError(f"expected {spec_type.__name__} or a list of them, found {_described(spec)}")
        if not isinstance(spec.name, str) or not NAME_PATTERN.fullmatch(spec.name):
            raise TypeError(f"expected a name of letters, digits and _.+- for a {spec_type.__name__}, "
                            f"found {spec.name!r}")
    return specs


def _described(value: object) -> str:
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"


class Catalog(Generic[T]):
    """Specs of one kind by name: the package's own, then the plugins of ``group``.

    The plugins are loaded the first time a name is looked up (:meth:`names`,
    :meth:`get`, ...), once per catalog: importing the module that holds a catalog
    imports no plugin. Looking up a built-in's name loads none either: no plugin can take
    that name (it would be refused), and finding the entry points costs more than
    ``vfopt plan`` takes (importlib.metadata and a scan of every installed distribution).
    A broken plugin is reported when the plugins are first needed: a name that is not
    built in, a listing, a registration.

    Parameters
    ----------
    kind
        What one entry is called in messages (``"solver"``).
    spec_type
        What the entries are (:class:`~vfopt.planning.specs.SolverSpec`, ...); an entry point
        returning anything else is skipped.
    builtins
        The package's own specs, in the order they are listed.
    group
        The entry-point group of the plugins, or None for none.
    entry_points
        Where the entry points come from (default :func:`installed_entry_points`; tests
        pass their own).
    deferred
        Built-ins whose specs are made only when first needed, listed after ``builtins``:
        ``(names, specs)`` pairs, ``specs()`` returning the specs of exactly ``names`` (a
        module imported only for them). Looking up one of those names calls its ``specs``
        alone; a listing, a registration or a plugin's load calls them all first. They are
        built-ins in everything else: their origin, their place in a listing, the names no
        plugin can take.
    """

    def __init__(
        self,
        kind: str,
        spec_type: type[T],
        builtins: Iterable[T] = (),
        group: Group | None = None,
        entry_points: EntryPoints = installed_entry_points,
        deferred: Iterable[tuple[tuple[str, ...], Callable[[], Iterable[T]]]] = (),
    ) -> None:
        self.kind = kind
        self._type = spec_type
        self._group = group
        self._entry_points = entry_points
        self._entries: dict[str, Entry[T]] = {}
        self._lock = threading.RLock()
        self._loaded = group is None
        for spec in builtins:
            self._add(Entry(spec, BUILTIN))
        self._rank = {name: i for i, name in enumerate(self._entries)}  # the built-ins' order
        self._deferred: dict[str, tuple[tuple[str, ...], Callable[[], Iterable[T]]]] = {}
        for names, make in deferred:
            for name in names:
                self._rank[name] = len(self._rank)
                self._deferred[name] = (names, make)

    def register(self, spec: T, origin: str = REGISTERED_IN_CODE) -> None:
        """Add ``spec``; a name already taken raises ``ValueError``."""
        with self._lock:
            self._ensure_loaded()
            taken = self._entries.get(spec.name)
            if taken is not None:
                raise ValueError(f"a {self.kind} named {spec.name!r} is already registered (from {taken.origin})")
            self._add(Entry(spec, origin))

    def unregister(self, name: str) -> None:
        """Remove ``name`` (:class:`UnknownNameError` if there is none)."""
        with self._lock:
            self._ensure_loaded()  # first: a plugin refused the name while it was taken stays refused
            self.entry(name)
            del self._entries[name]

    def names(self) -> tuple[str, ...]:
        return tuple(self.entries())

    def entries(self) -> dict[str, Entry[T]]:
        """Every entry by name, built-ins first (in their order), then the plugins'."""
        with self._lock:
            self._ensure_loaded()
            last = len(self._rank)
            return dict(sorted(self._entries.items(), key=lambda item: self._rank.get(item[0], last)))

    def __iter__(self) -> Iterator[T]:
        return iter([entry.spec for entry in self.entries().values()])

    def __contains__(self, name: object) -> bool:
        return name in self.entries()

    def get(self, name: str) -> T:
        """The spec of ``name``; :class:`UnknownNameError` (with the closest name) if there is none."""
        return self.entry(name).spec

    def origin(self, name: str) -> str:
        """Where ``name`` comes from: ``"vfopt"`` or a distribution's ``"name version"``."""
        return self.entry(name).origin

    def entry(self, name: str) -> Entry[T]:
        with self._lock:
            if name in self._deferred:
                self._make_deferred(name)
            found = self._entries.get(name)
        if found is not None and found.origin == BUILTIN:
            return found  # a plugin cannot take a built-in's name: no need to load them to answer
        entries = self.entries()
        try:
            return entries[name]
        except KeyError:
            raise UnknownNameError(
                f"unknown {self.kind} {name!r}{suggest(name, entries)} (known: {', '.join(entries)})"
            ) from None

    def _add(self, entry: Entry[T]) -> None:
        self._entries[entry.spec.name] = entry

    def _make_deferred(self, name: str) -> None:
        """Make the deferred built-ins that ``name`` is one of (under the lock)."""
        names, make = self._deferred[name]
        for other in names:
            del self._deferred[other]
        specs = {spec.name: spec for spec in make()}
        if set(specs) != set(names):
            raise RuntimeError(f"expected the deferred {self.kind}s {', '.join(names)}, found {', '.join(specs)}")
        for other in names:
            self._add(Entry(specs[other], BUILTIN))

    def _ensure_loaded(self) -> None:
        while self._deferred:
            self._make_deferred(next(iter(self._deferred)))
        if self._loaded:
            return
        self._loaded = True  # first: a plugin that looks names up while it loads sees what is there so far
        assert self._group is not None
        for entry_point in self._entry_points(self._group):
            self._load(entry_point)

    def _load(self, entry_point: metadata.EntryPoint) -> None:
        group = self._group
        assert group is not None
        where = f"plugin {entry_point.name!r} of {distribution_of(entry_point)} (entry point {group.value})"
        try:
            specs = load_entry_point(entry_point, self._type)
        except Exception as exc:  # contained: a broken plugin must not take the built-ins with it
            log.warning("skipped %s: %s: %s", where, type(exc).__name__, exc)
            return
        origin = distribution_of(entry_point).partition(" ")[0]
        for spec in specs:
            taken = self._entries.get(spec.name)
            if taken is None:
                self._add(Entry(spec, origin))
                continue
            by = f"the built-in {self.kind}" if taken.origin == BUILTIN else f"the {self.kind} from {taken.origin}"
            log.warning("refused %s %r of %s: the name is taken by %s", self.kind, spec.name, where, by)
