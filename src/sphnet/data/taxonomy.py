"""Taxonomies (the classes a model predicts) and the maps from each dataset's raw label ids onto them.

A :class:`Taxonomy` is data: a name, class names in id order (class 0 is always the ignore class: unlabelled
points, noise and what no class fits, skipped by losses and metrics) and an RGB colour per class. Shipped
taxonomies are YAML files under ``sphnet/data/label_maps/taxonomies/``; a user's own YAML of the same schema
works everywhere a name does::

    name: mytaxonomy
    classes:                        # in id order; the first is the ignore class (id 0)
      - {name: ignore, color: [0, 0, 0]}
      - {name: car, color: [100, 150, 245]}
    aliases: {unlabelled: ignore}   # optional: other spellings of class names

Class names are strings; a class named ``ignore``, ``unlabeled``, ``unlabelled`` or ``void`` must be the
first; a colour is three integers 0..255 (a class without one gets a generated colour); the name of a
shipped taxonomy means its classes and colours (a taxonomy of other classes needs a name of its own). A
key written twice in one mapping of a taxonomy or map YAML is an error, never a silent overwrite.

Shipped: ``sphnet5`` (the paper's five classes, the default: 0 ignore, 1 vehicle, 2 person, 3 ground,
4 man-made, 5 vegetation), ``semantickitti19`` (SemanticKITTI's 19 benchmark classes, semantic-kitti-api's
learning map) and ``nuscenes16`` (the nuScenes-lidarseg challenge's 16 classes).

A :class:`LabelMap` sends raw ids to the class ids of one taxonomy with one vectorised table lookup. Maps
are YAML data files: ``sphnet/data/label_maps/<dataset>.yaml`` into ``sphnet5`` (``<dataset>-s2ae.yaml``
holds the original code's map for parity, bugs included) and ``sphnet/data/label_maps/<taxonomy>/<dataset>
.yaml`` into the others; or a user's own YAML file of the same schema::

    name: mydataset                 # free text
    taxonomy: semantickitti19       # the taxonomy's name or the path of its YAML; default sphnet5
    default: null                   # class for raw ids the map does not list; null: such ids are an error
    classes:                        # class name (or id) -> list of raw ids
      car: [10, 252]
      road: [40, 60]
    inverse: {car: 10}              # optional: the raw id a class is written back as (default: its smallest)
    names: {10: car, 252: moving-car}   # optional: raw id -> raw class name

A raw id listed under two classes is an error.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from sphnet._io import yaml_problem
from sphnet.errors import LabelMapError

__all__ = [
    "CLASS_COLORS",
    "CLASS_NAMES",
    "DEFAULT_TAXONOMY",
    "IGNORE",
    "NUM_CLASSES",
    "SPHNET5",
    "LabelMap",
    "Taxonomy",
    "available_label_maps",
    "available_taxonomies",
    "class_id",
    "colorize",
    "dataset_raw_ids",
    "load_label_map",
    "load_taxonomy",
    "semantic_kitti_api_config",
    "unmapped_raw_ids",
]

#: The ignore class id of every taxonomy.
IGNORE = 0
#: Name of the default taxonomy (the paper's five classes).
DEFAULT_TAXONOMY = "sphnet5"
# uint8 labels everywhere, and 255 marks "not in the map" inside a LabelMap's lookup table
_MAX_CLASSES = 255


def _key(name: str) -> str:
    """Spelling-insensitive key of a class name: ``Man_Made`` and ``man-made`` are one class."""
    return str(name).strip().lower().replace("_", "-")


def _palette(n: int) -> np.ndarray:
    """`[n, 3]` uint8 distinct colours for a taxonomy that brings none: class 0 black, the others from
    Knuth's multiplicative hash, which spreads neighbouring ids over the colour cube."""
    h = (np.arange(n, dtype=np.uint64) * np.uint64(2654435761)) & np.uint64(0xFFFFFF)
    rgb = np.stack([(h >> np.uint64(s)) & np.uint64(0xFF) for s in (16, 8, 0)], axis=1).astype(np.uint8)
    if n:
        rgb[0] = 0
    return rgb


@dataclass(frozen=True, eq=False)
class Taxonomy:
    """The classes a model predicts: names in id order (class 0 = ignore) and an RGB colour each.

    Attributes:
        name: ``sphnet5``, ``semantickitti19``, ``nuscenes16`` or a user's name.
        class_names: `C` names, index = class id; ``class_names[0]`` is the ignore class.
        colors: `[C, 3]` uint8 RGB per class (read-only).
        description: free text.
        aliases: other spellings of class names (alias -> class name).
        source: file the taxonomy was loaded from, if any.

    Two taxonomies are equal when their names, class names and colours are.
    """

    name: str
    class_names: tuple[str, ...]
    colors: np.ndarray
    description: str = ""
    aliases: Mapping[str, str] = field(default_factory=dict)
    source: str | None = None

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.class_names)
        where = f"taxonomy '{self.name}'"
        if not 2 <= len(names) <= _MAX_CLASSES:
            raise LabelMapError(
                f"{where}: expected 2..{_MAX_CLASSES} classes (the ignore class first), got {len(names)}"
            )
        keys: dict[str, int] = {}
        for i, n in enumerate(names):
            if not n.strip():
                raise LabelMapError(f"{where}: class {i} has an empty name")
            if _key(n) in keys:
                raise LabelMapError(f"{where}: class name '{n}' occurs twice (ids {keys[_key(n)]} and {i})")
            keys[_key(n)] = i
        for alias, target in self.aliases.items():
            if _key(target) not in keys:
                raise LabelMapError(f"{where}: 'aliases': alias '{alias}' names the unknown class '{target}'")
            taken = keys.setdefault(_key(alias), keys[_key(target)])
            if taken != keys[_key(target)]:
                raise LabelMapError(
                    f"{where}: 'aliases': alias '{alias}' -> '{target}' is already a spelling of the class "
                    f"'{names[taken]}'; expected aliases that are no other class's name or alias"
                )
        colors = np.asarray(self.colors)
        if colors.shape != (len(names), 3) or (colors.size and (colors.min() < 0 or colors.max() > 255)):
            raise LabelMapError(
                f"{where}: expected one RGB colour [r, g, b] (0..255) per class, {len(names)} in all"
            )
        colors = colors.astype(np.uint8)
        colors.setflags(write=False)
        object.__setattr__(self, "class_names", names)
        object.__setattr__(self, "colors", colors)
        object.__setattr__(self, "_keys", keys)

    @property
    def num_classes(self) -> int:
        """C, the ignore class included (network outputs have this many channels)."""
        return len(self.class_names)

    def class_id(self, name_or_id: str | int) -> int:
        """Class id of a class name (any spelling of :func:`_key`, or an alias) or of an id ``0..C-1``.

        Raises:
            LabelMapError: unknown name or id out of range.
        """
        last = self.num_classes - 1
        if isinstance(name_or_id, bool):
            raise LabelMapError(f"class must be a name or an id 0..{last}, got {name_or_id!r}")
        if isinstance(name_or_id, int | np.integer):
            if 0 <= int(name_or_id) <= last:
                return int(name_or_id)
            raise LabelMapError(f"class id {name_or_id} is outside 0..{last} of taxonomy '{self.name}'")
        keys: dict[str, int] = self._keys  # type: ignore[attr-defined]
        if _key(name_or_id) in keys:
            return keys[_key(name_or_id)]
        raise LabelMapError(
            f"unknown class {name_or_id!r}; classes of taxonomy '{self.name}' are "
            f"{', '.join(self.class_names)}"
        )

    def colorize(self, classes: np.ndarray) -> np.ndarray:
        """RGB colours `[..., 3]` uint8 of class ids `[...]` (values 0..C-1)."""
        classes = np.asarray(classes)
        if classes.size and (classes.min() < 0 or classes.max() >= self.num_classes):
            raise LabelMapError(
                f"class ids must lie in 0..{self.num_classes - 1} (taxonomy '{self.name}'), "
                f"got {classes.min()}..{classes.max()}"
            )
        return self.colors[classes.astype(np.int64)]

    def to_dict(self) -> dict[str, Any]:
        """What checkpoints store: ``{"name", "class_names", "colors"}`` in plain types, and ``aliases``
        when the taxonomy has any (a user's label maps may name classes by them)."""
        out: dict[str, Any] = {
            "name": self.name,
            "class_names": list(self.class_names),
            "colors": self.colors.tolist(),
        }
        if self.aliases:
            out["aliases"] = {str(k): str(v) for k, v in self.aliases.items()}
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, source: str | None = None) -> Taxonomy:
        """Inverse of :meth:`to_dict`; without ``colors`` the classes get distinct generated colours."""
        try:
            names = [str(n) for n in d["class_names"]]
            colors = d.get("colors")
            aliases = d.get("aliases") or {}
            return cls(
                name=str(d.get("name") or "custom"),
                class_names=tuple(names),
                colors=_palette(len(names)) if colors is None else np.asarray(colors),
                aliases={str(k): str(v) for k, v in dict(aliases).items()},
                source=source,
            )
        except (KeyError, TypeError, ValueError) as err:
            raise LabelMapError(f"{source or 'taxonomy'}: expected name and class_names ({err})") from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Taxonomy):
            return NotImplemented
        return (
            self.name == other.name
            and self.class_names == other.class_names
            and np.array_equal(self.colors, other.colors)
        )

    def __hash__(self) -> int:
        return hash((self.name, self.class_names))

    def __repr__(self) -> str:
        return f"Taxonomy({self.name!r}, {self.num_classes} classes incl. {self.class_names[0]!r})"


def _shipped(*parts: str) -> Any:
    return resources.files("sphnet.data").joinpath("label_maps", *parts)


def available_taxonomies() -> list[str]:
    """Names of the taxonomies shipped with sphnet (``nuscenes16``, ``semantickitti19``, ``sphnet5``)."""
    return sorted(p.name[:-5] for p in _shipped("taxonomies").iterdir() if p.name.endswith(".yaml"))


def _read_text(path: Path, what: str) -> str:
    """The UTF-8 text of a user's ``what`` file; LabelMapError naming the file if missing or unreadable."""
    if not path.is_file():
        raise LabelMapError(f"{path}: {what} file does not exist")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise LabelMapError(f"{path}: {what} cannot be read ({err})") from None


class _DuplicateKey(yaml.YAMLError):
    """A key written twice in one YAML mapping (PyYAML would keep the last silently)."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key written twice in one mapping: in a label map the second
    ``vehicle:`` would silently drop the raw ids of the first."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        """The mapping of ``node``; :class:`_DuplicateKey` for a key its own entries repeat."""
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # '<<' merges may be overridden, as YAML means
            key = self.construct_object(key_node, deep=True)
            try:
                repeated = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: SafeLoader's own error follows
                continue
            if repeated:
                raise _DuplicateKey(
                    f"key '{key}' occurs twice in one mapping (line {key_node.start_mark.line + 1}); "
                    "expected each key once"
                )
        return super().construct_mapping(node, deep=deep)


def _read_yaml(text: str, source: str, what: str) -> dict[str, Any]:
    try:
        doc = yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader subclass: plain data only
    except _DuplicateKey as err:
        raise LabelMapError(f"{source}: {what}: {err}") from None
    except yaml.YAMLError as err:
        raise LabelMapError(f"{source}: {what} is not valid YAML ({yaml_problem(err)})") from err
    if not isinstance(doc, dict):
        raise LabelMapError(f"{source}: {what} must be a YAML mapping")
    return doc


#: Class names (:func:`_key`) that only the ignore class, id 0, may have.
_IGNORE_NAMES = frozenset({"ignore", "ignored", "unlabeled", "unlabelled", "void"})
_COLOR_FORM = "[r, g, b], three integers 0..255"


def _class_entry(entry: Any, i: int, source: str) -> tuple[str, np.ndarray | None]:
    """Name and colour (None: none given) of entry ``i`` of a taxonomy YAML's ``classes``.

    Raises:
        LabelMapError: an entry that is no ``{name: NAME, color: [r, g, b]}``, naming the file and entry.
    """
    where = f"{source}: classes[{i}]"
    if not isinstance(entry, dict) or "name" not in entry:
        raise LabelMapError(f"{where}: expected {{name: NAME, color: [r, g, b]}}, got {entry!r}")
    name = entry["name"]
    if not isinstance(name, str):
        raise LabelMapError(
            f"{where}: 'name' must be a string (quoted where YAML reads a number, yes/no, null), got {name!r}"
        )
    extra = sorted(f"'{k}'" for k in set(entry) - {"name", "color"})
    if extra:
        raise LabelMapError(f"{where} ('{name}'): unknown key(s) {', '.join(extra)}; known: name, color")
    if i > 0 and _key(name) in _IGNORE_NAMES:
        raise LabelMapError(
            f"{where}: '{name}' is an ignore class; expected the ignore class first (classes[0], id 0)"
        )
    color = entry.get("color")
    if color is None:
        return name, None
    if (
        not isinstance(color, list)
        or len(color) != 3
        or not all(isinstance(c, int) and not isinstance(c, bool) and 0 <= c <= 255 for c in color)
    ):
        raise LabelMapError(f"{where} ('{name}'): 'color' must be {_COLOR_FORM}, got {color!r}")
    return name, np.array(color, dtype=np.uint8)


def _parse_taxonomy(text: str, *, source: str, fallback_name: str) -> Taxonomy:
    doc = _read_yaml(text, source, "taxonomy")
    unknown = set(doc) - {"name", "description", "classes", "aliases"}
    if unknown:
        raise LabelMapError(
            f"{source}: unknown taxonomy key(s) {', '.join(sorted(map(str, unknown)))}; "
            "known: name, description, classes, aliases"
        )
    name = doc.get("name")
    if name is not None and not isinstance(name, str):
        raise LabelMapError(f"{source}: 'name' must be a string, got {name!r}")
    classes = doc.get("classes")
    form = "a list of {name: NAME, color: [r, g, b]} in id order, the ignore class first"
    if not isinstance(classes, list):
        raise LabelMapError(f"{source}: 'classes' must be {form}")
    if not 2 <= len(classes) <= _MAX_CLASSES:
        raise LabelMapError(
            f"{source}: 'classes' must list 2..{_MAX_CLASSES} classes (the ignore class first), "
            f"got {len(classes)}"
        )
    aliases = doc.get("aliases") or {}
    if not isinstance(aliases, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in aliases.items()
    ):
        raise LabelMapError(f"{source}: 'aliases' must map another spelling -> class name (strings)")
    entries = [_class_entry(c, i, source) for i, c in enumerate(classes)]
    colors = _palette(len(entries))
    for i, (_, color) in enumerate(entries):
        if color is not None:
            colors[i] = color
    try:
        return Taxonomy(
            name=name or fallback_name,
            class_names=tuple(n for n, _ in entries),
            colors=colors,
            description=str(doc.get("description") or ""),
            aliases=dict(aliases),
            source=source,
        )
    except LabelMapError as err:
        raise LabelMapError(f"{source}: {err}") from None


def _is_path(text: str) -> bool:
    return text.endswith((".yaml", ".yml")) or os.sep in text or Path(text).is_file()


def load_taxonomy(name_or_path: str | os.PathLike[str] | Taxonomy | None = None) -> Taxonomy:
    """A shipped taxonomy by name (None: ``sphnet5``; see :func:`available_taxonomies`) or a user's YAML
    file by path. A :class:`Taxonomy` is returned unchanged.

    Raises:
        LabelMapError: unknown name, unreadable or malformed YAML.
    """
    if isinstance(name_or_path, Taxonomy):
        return name_or_path
    text = DEFAULT_TAXONOMY if name_or_path is None else str(name_or_path)
    if _is_path(text):
        path = Path(text)
        taxonomy = _parse_taxonomy(_read_text(path, "taxonomy"), source=str(path), fallback_name=path.stem)
        _check_shipped_name(taxonomy, str(path))
        return taxonomy
    key = text.strip().lower()
    if key in _TAXONOMIES:
        return _TAXONOMIES[key]
    res = _shipped("taxonomies", f"{key}.yaml")
    if not res.is_file():
        raise LabelMapError(
            f"unknown taxonomy '{name_or_path}'; shipped: {', '.join(available_taxonomies())}; "
            "or pass the path of a YAML file"
        )
    taxonomy = _parse_taxonomy(
        res.read_text(encoding="utf-8"), source=f"sphnet:label_maps/taxonomies/{key}.yaml", fallback_name=key
    )
    _TAXONOMIES[key] = taxonomy
    return taxonomy


_TAXONOMIES: dict[str, Taxonomy] = {}


def _check_shipped_name(taxonomy: Taxonomy, source: str) -> None:
    """Refuse a user's taxonomy file that takes the name of a shipped taxonomy but not its classes and
    colours: sphnet would pick the shipped label maps for it by that name, and a checkpoint of it would be
    read as the shipped taxonomy (and refused for its other classes) at evaluation."""
    key = taxonomy.name.strip().lower()
    if key not in available_taxonomies():
        return
    shipped = load_taxonomy(key)
    if taxonomy.class_names != shipped.class_names or not np.array_equal(taxonomy.colors, shipped.colors):
        raise LabelMapError(
            f"{source}: 'name': '{taxonomy.name}' is the name of a shipped taxonomy with other classes or "
            f"colours ({', '.join(shipped.class_names)}); expected a name of your own for your classes"
        )


#: The paper's five classes, sphnet's default taxonomy.
SPHNET5: Taxonomy = load_taxonomy(DEFAULT_TAXONOMY)
#: Class names of :data:`SPHNET5`, index = class id.
CLASS_NAMES: tuple[str, ...] = SPHNET5.class_names
#: Number of classes of :data:`SPHNET5` including ignore.
NUM_CLASSES = SPHNET5.num_classes
#: `[6, 3]` uint8 RGB colour of each class of :data:`SPHNET5` (ignore black; close to SemanticKITTI's).
CLASS_COLORS: np.ndarray = SPHNET5.colors


def class_id(name_or_id: str | int) -> int:
    """Class id of a :data:`SPHNET5` class name (``"man-made"``, ``"man_made"``, ``"manmade"`` all work)
    or of an id 0..5 (:meth:`Taxonomy.class_id` of another taxonomy).

    Raises:
        LabelMapError: unknown name or id out of range.
    """
    return SPHNET5.class_id(name_or_id)


def colorize(classes: np.ndarray) -> np.ndarray:
    """RGB colours `[..., 3]` uint8 of :data:`SPHNET5` class ids `[...]` (values 0..5)."""
    return SPHNET5.colorize(classes)


@dataclass(frozen=True)
class LabelMap:
    """Raw dataset label ids -> class ids of one taxonomy.

    Attributes:
        name: map name (``semantickitti``, or the YAML file's ``name``).
        table: raw id -> class id (0..C-1).
        default: class id for raw ids missing from ``table``; None makes them an error.
        raw_names: raw id -> raw class name, where known.
        source: file the map was loaded from, if any.
        taxonomy: the classes it maps onto (default :data:`SPHNET5`).
        representatives: class id -> the raw id it is written back as (:meth:`inverse`), where the YAML's
            ``inverse`` names one; the other classes take their smallest raw id.
    """

    name: str
    table: Mapping[int, int]
    default: int | None = None
    raw_names: Mapping[int, str] = field(default_factory=dict)
    source: str | None = None
    taxonomy: Taxonomy = SPHNET5
    representatives: Mapping[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for raw, cls in self.table.items():
            if not 0 <= int(raw) < 1 << 24:
                raise LabelMapError(f"label map '{self.name}': raw id {raw} is outside 0..2**24-1")
            self.taxonomy.class_id(int(cls))
        if self.default is not None:
            self.taxonomy.class_id(self.default)
        for cls, raw in self.representatives.items():
            if self.table.get(int(raw)) != int(cls):
                raise LabelMapError(
                    f"label map '{self.name}': 'inverse' writes class "
                    f"'{self.taxonomy.class_names[int(cls)]}' as raw id {raw}, which the map does not send "
                    "to that class"
                )
        keys = np.array(sorted(int(k) for k in self.table), dtype=np.int64)
        lut = np.full(int(keys.max()) + 1 if keys.size else 0, 255, dtype=np.uint8)
        for raw, cls in self.table.items():
            lut[int(raw)] = int(cls)
        object.__setattr__(self, "_lut", lut)

    @classmethod
    def from_classes(
        cls,
        name: str,
        classes: Mapping[str | int, Iterable[int]],
        *,
        default: str | int | None = None,
        raw_names: Mapping[int, str] | None = None,
        source: str | None = None,
        taxonomy: Taxonomy = SPHNET5,
        inverse: Mapping[str | int, int] | None = None,
    ) -> LabelMap:
        """Build a map from ``{class name or id: [raw ids]}``; a raw id under two classes is an error.

        ``inverse``: ``{class name or id: raw id}``, the raw id each listed class is written back as.
        """
        table: dict[int, int] = {}
        names = taxonomy.class_names
        for cname, raws in classes.items():
            cid = _class_of(taxonomy, cname, name, "classes")
            if raws is None:
                continue
            if isinstance(raws, str | bytes) or not isinstance(raws, Iterable):
                raise LabelMapError(f"label map '{name}': class '{cname}' must list raw ids, got {raws!r}")
            for raw in raws:
                if isinstance(raw, bool) or not isinstance(raw, int | np.integer):
                    raise LabelMapError(
                        f"label map '{name}': raw id {raw!r} under '{cname}' is not an integer"
                    )
                raw = int(raw)
                if raw in table and table[raw] != cid:
                    raise LabelMapError(
                        f"label map '{name}': raw id {raw} is listed under both "
                        f"'{names[table[raw]]}' and '{names[cid]}'"
                    )
                table[raw] = cid
        representatives = {}
        for cname, raw in (inverse or {}).items():
            if isinstance(raw, bool) or not isinstance(raw, int | np.integer):
                raise LabelMapError(
                    f"label map '{name}': 'inverse' of '{cname}' must be a raw id, got {raw!r}"
                )
            representatives[_class_of(taxonomy, cname, name, "inverse")] = int(raw)
        return cls(
            name=name,
            table=table,
            default=None if default is None else _class_of(taxonomy, default, name, "default"),
            raw_names=dict(raw_names or {}),
            source=source,
            taxonomy=taxonomy,
            representatives=representatives,
        )

    @property
    def raw_ids(self) -> np.ndarray:
        """Sorted `[K]` int64 raw ids the map lists."""
        return np.array(sorted(self.table), dtype=np.int64)

    def raw_ids_named(self, name: str) -> np.ndarray:
        """Sorted `[k]` int64 raw ids whose raw class name (``names``) is ``name``, in any spelling of
        class names (``Traffic_Sign`` = ``traffic-sign``); empty when none is."""
        key = _key(name)
        return np.array(sorted(r for r, n in self.raw_names.items() if _key(n) == key), dtype=np.int64)

    def map(self, raw: np.ndarray, *, where: str | None = None) -> np.ndarray:
        """Class ids `[...]` uint8 of raw ids `[...]` (any integer dtype).

        ``out = table[raw]``, and ``default`` for ids the table lacks.

        Args:
            raw: raw label ids.
            where: what the labels come from (a file path), named in the error message.

        Raises:
            LabelMapError: ids the map does not list (and no default), listing them with their counts.
        """
        raw = np.asarray(raw)
        if raw.dtype.kind not in "iu":
            if raw.dtype.kind == "f" and np.all(np.isfinite(raw)) and np.all(raw == np.round(raw)):
                raw = raw.astype(np.int64)
            else:
                raise LabelMapError(f"label map '{self.name}': raw labels must be integers, got {raw.dtype}")
        lut: np.ndarray = self._lut  # type: ignore[attr-defined]
        r = raw.astype(np.int64, copy=False)
        inside = (r >= 0) & (r < lut.shape[0])
        out = np.full(r.shape, 255, dtype=np.uint8)
        out[inside] = lut[r[inside]]
        unknown = out == 255
        if unknown.any():
            if self.default is None:
                ids, counts = np.unique(r[unknown], return_counts=True)
                shown = ", ".join(
                    f"{i} ({c} points)" for i, c in zip(ids[:20].tolist(), counts[:20].tolist(), strict=True)
                )
                more = f" and {len(ids) - 20} more" if len(ids) > 20 else ""
                src = f"{where}: " if where else ""
                raise LabelMapError(
                    f"{src}raw label ids missing from label map '{self.name}': "
                    f"{shown}{more}; add them to the map's YAML (or set its 'default')"
                )
            out[unknown] = self.default
        return out

    def __call__(self, raw: np.ndarray) -> np.ndarray:
        return self.map(raw)

    def inverse(self) -> np.ndarray:
        """`[C]` int64: the raw id each class is written back as (``inverse`` of the YAML, else the class's
        smallest raw id); -1 for a class the map sends no raw id to. ``map(inverse()[c]) == c``."""
        out = np.full(self.taxonomy.num_classes, -1, dtype=np.int64)
        for raw in sorted(self.table, reverse=True):  # the smallest raw id of a class is written last
            out[self.table[raw]] = raw
        for cls, raw in self.representatives.items():
            out[cls] = raw
        return out

    def to_dict(self) -> dict[str, Any]:
        """The YAML schema of this map (``name``, ``taxonomy``, ``default``, ``classes``, ``inverse``,
        ``names``)."""
        names = self.taxonomy.class_names
        classes: dict[str, list[int]] = {n: [] for n in names}
        for raw in sorted(self.table):
            classes[names[self.table[raw]]].append(int(raw))
        return {
            "name": self.name,
            "taxonomy": self.taxonomy.name,
            "default": None if self.default is None else names[self.default],
            "classes": classes,
            "inverse": {names[c]: int(r) for c, r in sorted(self.representatives.items())},
            "names": {int(k): v for k, v in sorted(self.raw_names.items())},
        }


def _class_of(taxonomy: Taxonomy, name_or_id: Any, map_name: str, key: str) -> int:
    """:meth:`Taxonomy.class_id` of a class a label map names under ``key``; its LabelMapError names the
    map and the key."""
    try:
        return taxonomy.class_id(name_or_id)
    except LabelMapError as err:
        raise LabelMapError(f"label map '{map_name}': '{key}': {err}") from None


_ALIASES = {
    "kitti": "semantickitti",
    "semantic-kitti": "semantickitti",
    "semantic_kitti": "semantickitti",
    "simulated": "semantickitti",
    "usl": "semanticusl",
    "semantic-usl": "semanticusl",
    "poss": "semanticposs",
    "semantic-poss": "semanticposs",
    "nuscenes-lidarseg": "nuscenes",
    "lidarseg": "nuscenes",
    "pc-urban": "pcurban",
    "pc_urban": "pcurban",
    "waymo-v2": "waymo",
}


def _map_folder(taxonomy: Taxonomy) -> tuple[str, ...]:
    """Where the shipped maps into ``taxonomy`` lie (``label_maps/`` for sphnet5)."""
    return () if taxonomy.name == DEFAULT_TAXONOMY else (taxonomy.name,)


def available_label_maps(taxonomy: str | Taxonomy | None = None) -> list[str]:
    """Names of the label maps shipped into ``taxonomy`` (default ``sphnet5``: ``semantickitti``,
    ``semantickitti-s2ae``, ...; ``semantickitti19``: ``semantickitti``, ``semanticusl``)."""
    t = load_taxonomy(taxonomy)
    folder = _shipped(*_map_folder(t))
    if not folder.is_dir():
        return []
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_label_map(
    name_or_path: str | os.PathLike[str] | LabelMap, taxonomy: str | os.PathLike[str] | Taxonomy | None = None
) -> LabelMap:
    """Load a shipped label map by name (see :func:`available_label_maps`; aliases such as ``kitti`` work)
    or a user's YAML file by path. A :class:`LabelMap` is returned unchanged.

    Args:
        name_or_path: the map.
        taxonomy: the taxonomy the map must map into (a name, a YAML path or a :class:`Taxonomy`). None:
            a shipped name means its ``sphnet5`` map, a file its own ``taxonomy`` key.

    Raises:
        LabelMapError: unknown name, no shipped map of that name into ``taxonomy``, a map into another
            taxonomy, unreadable or malformed YAML.
    """
    wanted = None if taxonomy is None else load_taxonomy(taxonomy)
    if isinstance(name_or_path, LabelMap):
        if wanted is not None and name_or_path.taxonomy != wanted:
            raise LabelMapError(
                f"label map '{name_or_path.name}' maps into taxonomy '{name_or_path.taxonomy.name}', "
                f"expected '{wanted.name}'"
            )
        return name_or_path
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name.endswith((".yaml", ".yml")) or path.is_file():
        text = _read_text(path, "label map")
        return _parse_label_map(text, source=str(path), fallback_name=path.stem, taxonomy=wanted)
    target = SPHNET5 if wanted is None else wanted
    key = text_name.strip().lower()
    suffix = ""
    if key.endswith("-s2ae"):
        key, suffix = key[:-5], "-s2ae"
    key = _ALIASES.get(key, key) + suffix
    res = _shipped(*_map_folder(target), f"{key}.yaml")
    if not res.is_file():
        shipped = available_label_maps(target)
        if target.name != DEFAULT_TAXONOMY and key in available_label_maps():
            raise LabelMapError(
                f"no shipped label map of '{name_or_path}' into taxonomy '{target.name}' (shipped into it: "
                f"{', '.join(shipped) or 'none'}); give the path of a YAML map of '{name_or_path}' raw ids "
                f"into it (schema: sphnet.data.taxonomy; 'taxonomy: {target.name}')"
            )
        raise LabelMapError(
            f"unknown label map '{name_or_path}'; shipped maps into '{target.name}': "
            f"{', '.join(shipped) or 'none'}; or pass the path of a YAML file"
        )
    folder = "/".join(("label_maps", *_map_folder(target), f"{key}.yaml"))
    return _parse_label_map(
        res.read_text(encoding="utf-8"), source=f"sphnet:{folder}", fallback_name=key, taxonomy=target
    )


def _parse_label_map(text: str, *, source: str, fallback_name: str, taxonomy: Taxonomy | None) -> LabelMap:
    doc = _read_yaml(text, source, "label map")
    if not isinstance(doc.get("classes"), dict):
        raise LabelMapError(f"{source}: label map needs a 'classes' mapping of class name -> list of raw ids")
    known = {"name", "taxonomy", "description", "default", "classes", "inverse", "names", "raw_ids", "source"}
    unknown_keys = set(doc) - known
    if unknown_keys:
        raise LabelMapError(
            f"{source}: unknown label map key(s) {', '.join(sorted(map(str, unknown_keys)))}; "
            "known: name, taxonomy, description, default, classes, inverse, names"
        )
    map_name = doc.get("name")
    if map_name is not None and not isinstance(map_name, str):
        raise LabelMapError(f"{source}: 'name' must be a string, got {map_name!r}")
    given = doc.get("taxonomy")
    if given is not None and not isinstance(given, str):
        raise LabelMapError(
            f"{source}: 'taxonomy' must be a taxonomy's name or the path of its YAML, got {given!r}"
        )
    declared = given or DEFAULT_TAXONOMY
    if taxonomy is not None:
        if not _declares(declared, source, taxonomy):
            raise LabelMapError(
                f"{source}: the label map is for taxonomy '{declared}'"
                f"{' (no taxonomy key)' if 'taxonomy' not in doc else ''}, the run uses '{taxonomy.name}'; "
                f"map the raw ids into '{taxonomy.name}' and write 'taxonomy: {taxonomy.name}' in it"
            )
    else:
        taxonomy = _declared(declared, source)
    names = doc.get("names") or {}
    names_form = f"{source}: 'names' must map raw id (an integer) -> raw class name"
    if not isinstance(names, dict):
        raise LabelMapError(names_form)
    raw_names: dict[int, str] = {}
    for k, v in names.items():
        try:
            if isinstance(k, bool):
                raise ValueError(k)
            raw_names[int(k)] = str(v)
        except (TypeError, ValueError):
            raise LabelMapError(f"{names_form}, got the key {k!r}") from None
    inverse = doc.get("inverse") or {}
    if not isinstance(inverse, dict):
        raise LabelMapError(f"{source}: 'inverse' must map class name -> raw id")
    try:
        return LabelMap.from_classes(
            map_name or fallback_name,
            doc["classes"],
            default=doc.get("default"),
            raw_names=raw_names,
            source=source,
            taxonomy=taxonomy,
            inverse=inverse,
        )
    except LabelMapError as err:
        raise LabelMapError(f"{source}: {err}") from err
    except (TypeError, ValueError) as err:
        raise LabelMapError(f"{source}: malformed label map ({err})") from err


def _declared_path(declared: str, source: str) -> Path:
    """The file a map's ``taxonomy`` path names: relative paths are relative to the map's folder."""
    if not Path(declared).is_absolute() and not source.startswith("sphnet:"):
        return Path(source).parent / declared
    return Path(declared)


def _declared(declared: str, source: str) -> Taxonomy:
    """The taxonomy a map file names: a shipped name, or a YAML path relative to the map's folder.

    Raises:
        LabelMapError: naming the map file and its ``taxonomy`` key, when that taxonomy cannot be loaded.
    """
    target = str(_declared_path(declared, source)) if _is_path(declared) else declared
    try:
        return load_taxonomy(target)
    except LabelMapError as err:
        raise LabelMapError(f"{source}: 'taxonomy': {err}") from None


def _declares(declared: str, source: str, taxonomy: Taxonomy) -> bool:
    """Whether a map's ``taxonomy`` value names ``taxonomy``: by its name, or by the path of its YAML.

    A path whose file is gone (a checkpoint carries the taxonomy; its YAML may have been moved) names
    ``taxonomy`` when the file's stem is the taxonomy's name, as a YAML without a ``name`` key would be.

    Raises:
        LabelMapError: a path of another stem that does not exist, or a taxonomy YAML that is malformed.
    """
    if declared == taxonomy.name:
        return True
    if not _is_path(declared):
        return False
    path = _declared_path(declared, source)
    if not path.exists():
        if path.stem == taxonomy.name:
            return True
        raise LabelMapError(
            f"{source}: 'taxonomy': {path} does not exist and the taxonomy asked for is "
            f"'{taxonomy.name}'; expected 'taxonomy: {taxonomy.name}' or the path of its YAML"
        )
    return _declared(declared, source) == taxonomy


def dataset_raw_ids(dataset: str) -> dict[int, str]:
    """Every raw id a shipped dataset's labels use, with its raw class name where known (``""`` else):
    the ids its ``sphnet5`` map lists (``semantickitti``, ``nuscenes``, ...; aliases work)."""
    reference = load_label_map(dataset)
    return {
        int(r): reference.raw_names.get(int(r), "") for r in sorted({*reference.table, *reference.raw_names})
    }


def unmapped_raw_ids(label_map: LabelMap, dataset: str) -> dict[int, str]:
    """The raw ids of ``dataset`` (:func:`dataset_raw_ids`) that ``label_map`` sends nowhere: those it does
    not list when it has no ``default`` (else none), with their raw class names."""
    if label_map.default is not None:
        return {}
    return {r: n for r, n in dataset_raw_ids(dataset).items() if r not in label_map.table}


def semantic_kitti_api_config(label_map: LabelMap, sequences: Sequence[str | int] = ()) -> dict[str, Any]:
    """The dataset config of semantic-kitti-api (``--datacfg`` of its ``evaluate_semantics.py``) for a map of
    SemanticKITTI raw ids into a taxonomy: ``labels`` (raw id -> name), ``color_map`` (raw id -> BGR, the
    colour of its class), ``learning_map`` (the map), ``learning_map_inv`` (:meth:`LabelMap.inverse`),
    ``learning_ignore`` (class 0 only) and ``split`` (every split lists ``sequences``, so that the api scores
    exactly those whichever split it is asked for).

    Raises:
        LabelMapError: a map with a ``default`` (the api lists every raw id) or a class without a raw id.
    """
    if label_map.default is not None:
        raise LabelMapError(f"label map '{label_map.name}': the api needs every raw id listed, not a default")
    inverse = label_map.inverse()
    missing = [label_map.taxonomy.class_names[c] for c in np.flatnonzero(inverse < 0)]
    if missing:
        raise LabelMapError(
            f"label map '{label_map.name}': no raw id for the class(es) {', '.join(missing)}; "
            "semantic-kitti-api needs one per class"
        )
    colors = label_map.taxonomy.colors
    raw = sorted(label_map.table)
    seqs = [int(s) for s in sequences]
    return {
        "labels": {r: label_map.raw_names.get(r, f"raw-{r}") for r in raw},
        "color_map": {r: colors[label_map.table[r]][::-1].tolist() for r in raw},
        "learning_map": {r: int(label_map.table[r]) for r in raw},
        "learning_map_inv": {c: int(r) for c, r in enumerate(inverse.tolist())},
        "learning_ignore": {c: c == IGNORE for c in range(label_map.taxonomy.num_classes)},
        "split": {"train": seqs, "valid": seqs, "test": seqs},
    }
