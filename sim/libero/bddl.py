"""A LIBERO task's BDDL file as typed records: its scene (objects, fixtures, regions) and goal.

LIBERO writes a task as a BDDL problem (an s-expression). The goal is a conjunction
`(And atom ...)` of predicates over named objects, fixtures and regions; a region is declared
inside its owner (`(cook_region (:target flat_stove_1))`) and named in predicates as
`<owner>_<region>` (`flat_stove_1_cook_region`), as libero's own parser names it.

The predicates an expert can act on are typed (`On`, `In`, `Open`, `Close`, `TurnOn`,
`TurnOff`); any other predicate libero knows (`Up`, `Stack`, ...) or a connective other than
`And` is kept as an `Unsupported` record, so that a caller reports it rather than loses it.
The parser reads the text alone; only `suite_bddl_files` (which lists a suite's files in
LIBERO's benchmark order) imports libero.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal, TypeAlias

from sim.errors import SimError

Sexp: TypeAlias = "str | list[Sexp]"
Kind = Literal["object", "fixture", "region"]


class BddlError(SimError):
    """A BDDL file that does not parse, or whose goal names something it never declares."""


@dataclass(frozen=True)
class Region:
    """A named region: `name` as predicates use it, its `owner` (a fixture or the table).

    ranges: the table regions' (x_min, y_min, x_max, y_max) rectangles (m, in the owner's
    frame), empty for a fixture's own regions (whose geometry is the fixture's sites).
    """

    name: str
    owner: str
    local: str
    ranges: tuple[tuple[float, float, float, float], ...] = ()


@dataclass(frozen=True)
class On:
    """`obj` rests on `support` (an object or a region)."""

    obj: str
    support: str


@dataclass(frozen=True)
class In:
    """`obj` is inside `container` (an object, a fixture or a fixture's region)."""

    obj: str
    container: str


@dataclass(frozen=True)
class Open:
    """`target` (a fixture, or a drawer's region) is open."""

    target: str


@dataclass(frozen=True)
class Close:
    """`target` (a fixture, or a drawer's region) is closed."""

    target: str


@dataclass(frozen=True)
class TurnOn:
    """`target` (a fixture with a switch or knob) is on."""

    target: str


@dataclass(frozen=True)
class TurnOff:
    """`target` is off."""

    target: str


@dataclass(frozen=True)
class Unsupported:
    """A goal term no expert acts on: the predicate (lowercase) and its arguments as written."""

    predicate: str
    args: tuple[str, ...]


Atom: TypeAlias = On | In | Open | Close | TurnOn | TurnOff

_BINARY: dict[str, type[On] | type[In]] = {"on": On, "in": In}
_UNARY: dict[str, type[Open] | type[Close] | type[TurnOn] | type[TurnOff]] = {
    "open": Open,
    "close": Close,
    "turnon": TurnOn,
    "turnoff": TurnOff,
}


@dataclass(frozen=True)
class BddlTask:
    """One parsed BDDL problem.

    objects / fixtures: name -> category (`akita_black_bowl_1` -> `akita_black_bowl`);
    goal: the supported atoms in file order; unsupported: every other goal term, in file order.
    """

    problem: str
    language: str
    objects: dict[str, str]
    fixtures: dict[str, str]
    regions: dict[str, Region]
    goal: tuple[Atom, ...]
    unsupported: tuple[Unsupported, ...] = field(default=())

    @property
    def supported(self) -> bool:
        """Every goal term is a typed atom."""
        return not self.unsupported

    def kind(self, name: str) -> Kind:
        """Whether `name` is an object, a fixture or a region of this scene."""
        if name in self.objects:
            return "object"
        if name in self.fixtures:
            return "fixture"
        if name in self.regions:
            return "region"
        raise BddlError(f"{name!r} is not declared in problem {self.problem!r}")


def tokenize(text: str) -> list[str]:
    """Parentheses and bare words; `;` starts a comment to the end of the line."""
    lines = (line.split(";", 1)[0] for line in text.splitlines())
    return " ".join(lines).replace("(", " ( ").replace(")", " ) ").split()


def read_sexp(text: str) -> list[Sexp]:
    """The single top-level list of `text`."""
    stack: list[list[Sexp]] = [[]]
    for token in tokenize(text):
        if token == "(":
            stack.append([])
        elif token == ")":
            if len(stack) == 1:
                raise BddlError("unbalanced ')'")
            done = stack.pop()
            stack[-1].append(done)
        else:
            stack[-1].append(token)
    if len(stack) != 1:
        raise BddlError("unbalanced '('")
    top = stack[0]
    if len(top) != 1 or not isinstance(top[0], list):
        raise BddlError("a BDDL problem is one (define ...) list")
    return top[0]


def _words(group: list[Sexp], what: str) -> list[str]:
    if not all(isinstance(item, str) for item in group):
        raise BddlError(f"{what}: expected bare words")
    return [str(item) for item in group]


def _typed_names(group: list[Sexp], what: str) -> dict[str, str]:
    """`a b - kind c - other` -> {a: kind, b: kind, c: other}."""
    words = _words(group, what)
    names: dict[str, str] = {}
    pending: list[str] = []
    i = 0
    while i < len(words):
        if words[i] == "-":
            if i + 1 >= len(words):
                raise BddlError(f"{what}: '-' without a category")
            names.update(dict.fromkeys(pending, words[i + 1]))
            pending, i = [], i + 2
        else:
            pending.append(words[i])
            i += 1
    if pending:
        raise BddlError(f"{what}: {pending} without a category")
    return names


def _region(item: Sexp) -> Region:
    if not isinstance(item, list) or not item or not isinstance(item[0], str):
        raise BddlError(f"bad region declaration {item!r}")
    local = item[0]
    owner = ""
    ranges: list[tuple[float, float, float, float]] = []
    for attribute in item[1:]:
        if not isinstance(attribute, list) or not attribute:
            raise BddlError(f"region {local}: bad attribute {attribute!r}")
        if attribute[0] == ":target" and len(attribute) == 2 and isinstance(attribute[1], str):
            owner = attribute[1]
        elif attribute[0] == ":ranges" and len(attribute) == 2 and isinstance(attribute[1], list):
            for rect in attribute[1]:
                if not isinstance(rect, list) or len(rect) != 4:
                    raise BddlError(f"region {local}: a range is 4 numbers, got {rect!r}")
                x0, y0, x1, y1 = (float(str(v)) for v in rect)
                ranges.append((x0, y0, x1, y1))
    if not owner:
        raise BddlError(f"region {local}: no :target")
    return Region(f"{owner}_{local}", owner, local, tuple(ranges))


def _goal_terms(goal: Sexp) -> list[list[Sexp]]:
    """The conjuncts of a goal: `(And a b)` -> [a, b]; a bare atom -> [atom]."""
    if not isinstance(goal, list) or not goal or not isinstance(goal[0], str):
        raise BddlError(f"bad goal {goal!r}")
    if goal[0].lower() == "and":
        terms = goal[1:]
        if not all(isinstance(t, list) and t for t in terms):
            raise BddlError(f"bad conjunct in {goal!r}")
        return [t for t in terms if isinstance(t, list)]
    return [goal]


def _flat(term: Sexp) -> tuple[str, ...]:
    """A term's words, nested lists flattened (how an unsupported term is reported)."""
    if isinstance(term, str):
        return (term,)
    return tuple(word for item in term for word in _flat(item))


def parse_bddl(text: str) -> BddlTask:
    """Parse a BDDL problem; raises `BddlError` on malformed text or undeclared goal names."""
    define = read_sexp(text)
    if not define or define[0] != "define":
        raise BddlError("a BDDL problem starts with (define ...)")
    problem, language = "", ""
    objects: dict[str, str] = {}
    fixtures: dict[str, str] = {}
    regions: dict[str, Region] = {}
    goal_sexp: Sexp | None = None
    for group in define[1:]:
        if not isinstance(group, list) or not group or not isinstance(group[0], str):
            raise BddlError(f"bad section {group!r}")
        head, body = group[0], group[1:]
        if head == "problem":
            problem = " ".join(_words(body, "problem"))
        elif head == ":language":
            language = " ".join(_words(body, ":language"))
        elif head == ":objects":
            objects = _typed_names(body, ":objects")
        elif head == ":fixtures":
            fixtures = _typed_names(body, ":fixtures")
        elif head == ":regions":
            for item in body:
                region = _region(item)
                regions[region.name] = region
        elif head == ":goal":
            if len(body) != 1:
                raise BddlError(":goal holds one expression")
            goal_sexp = body[0]
    if goal_sexp is None:
        raise BddlError(f"problem {problem!r} has no :goal")
    task = BddlTask(problem, language, objects, fixtures, regions, ())
    atoms: list[Atom] = []
    unsupported: list[Unsupported] = []
    for term in _goal_terms(goal_sexp):
        written = term[0]
        if not isinstance(written, str):
            raise BddlError(f"bad goal term {term!r}")
        predicate = written.lower()
        args = term[1:]
        if not all(isinstance(a, str) for a in args) or (
            predicate not in _BINARY and predicate not in _UNARY
        ):
            unsupported.append(Unsupported(predicate, _flat(args)))
            continue
        names = [str(a) for a in args]
        for name in names:
            task.kind(name)  # undeclared names are an error, not an unsupported goal
        if predicate in _BINARY:
            if len(names) != 2:
                raise BddlError(f"({written} ...) takes 2 arguments, got {names}")
            atoms.append(_BINARY[predicate](names[0], names[1]))
        else:
            if len(names) != 1:
                raise BddlError(f"({written} ...) takes 1 argument, got {names}")
            atoms.append(_UNARY[predicate](names[0]))
    return BddlTask(problem, language, objects, fixtures, regions, tuple(atoms), tuple(unsupported))


def read_bddl(path: str | Path) -> BddlTask:
    """Parse the BDDL file at `path`; its name is in every error."""
    path = Path(path)
    try:
        return parse_bddl(path.read_text())
    except BddlError as error:
        raise BddlError(f"{path}: {error}") from None


def atom_predicate(atom: Atom | Unsupported) -> str:
    """The predicate's name as LIBERO writes it (`On`, `TurnOn`; an unsupported one as read)."""
    if isinstance(atom, Unsupported):
        return atom.predicate
    return type(atom).__name__


@dataclass(frozen=True)
class SuiteTask:
    """One task of a libero benchmark suite: its position, name and BDDL file."""

    index: int
    name: str
    path: Path


def suite_bddl_files(libero_suite: str) -> tuple[SuiteTask, ...]:
    """The tasks of a libero suite (`libero_goal`, `libero_10`, `libero_90`, ...), in benchmark
    order (task order 0), with the paths of their BDDL files in the installed libero."""
    from sim.libero.config import import_libero

    import_libero()
    from libero.libero import benchmark, get_libero_path

    suites = benchmark.get_benchmark_dict()
    if libero_suite not in suites:
        raise BddlError(f"unknown libero suite {libero_suite!r}; known: {', '.join(suites)}")
    bench = suites[libero_suite]()
    root = Path(get_libero_path("bddl_files"))
    tasks = (bench.get_task(i) for i in range(bench.n_tasks))
    return tuple(
        SuiteTask(i, t.name, root / t.problem_folder / t.bddl_file) for i, t in enumerate(tasks)
    )
