"""The campaign file: its format, schema, revisions, locking and column spec.

Campaign files are JSON, validated against one schema (:data:`CAMPAIGN_SCHEMA`) on load
(:func:`read_campaign_file`), written atomically under a lock (:func:`write_campaign_file`),
and carry a revision: a save refuses to overwrite a revision it did not load, so two processes
or two objects cannot silently drop each other's tells. ``spec_sha256`` covers the whole column
spec (:func:`spec_digest`); anything a file could not give back as it went in is refused
before it is written (:func:`check_round_trip`).
"""

from __future__ import annotations

import copy
import functools
import glob
import hashlib
import json
import math
import os
import stat
import uuid
import warnings
from pathlib import Path
from typing import Callable

import fastjsonschema
import jsonschema
import numpy as np
from filelock import FileLock, Timeout

from icee_bo.core.params import json_scalar
from icee_bo.core.trials import STORED_STATES
from icee_bo.errors import CampaignFileError, InputError

__all__ = ["CAMPAIGN_SCHEMA", "FILE_FORMAT", "FILE_VERSION", "SPEC_KEYS", "read_campaign_file", "write_campaign_file",
           "spec_digest", "spec_difference", "check_round_trip", "check_encoding", "decode_candidates"]

FILE_FORMAT = "icee-bo-campaign"
FILE_VERSION = 3  # 3: the column spec (names, kinds, dtypes, levels, flags, index labels) is hashed
STATUSES = tuple(s.value for s in STORED_STATES)


_index = {"type": "integer", "minimum": 0}
_time = {"type": ["number", "null"]}
CAMPAIGN_SCHEMA: dict = {
    "type": "object",
    "required": ["format", "version", "revision", "fingerprint", "spec_sha256", "n", "maximize", "seed", "n_init",
                 "trials", "rng_state", "candidates", "settings"],
    "properties": {
        "format": {"const": FILE_FORMAT},
        "version": {"type": "integer", "const": FILE_VERSION},
        "revision": {"type": "integer", "minimum": 0},
        "fingerprint": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "spec_sha256": {"type": "string", "pattern": "^[0-9a-f]{64}$"},
        "n": {"type": "integer", "minimum": 1},
        "maximize": {"type": "boolean"},
        "seed": {"type": ["integer", "null"], "minimum": 0},
        "n_init": {"type": "integer", "minimum": 1},
        "trials": {"type": "array", "items": {
            "type": "object", "required": ["index", "status", "value", "asked_at", "told_at"],
            "additionalProperties": False,
            "properties": {"index": _index, "status": {"enum": list(STATUSES)}, "value": {"type": ["number", "null"]},
                           "asked_at": _time, "told_at": _time}}},
        "queue": {"type": "array", "items": _index, "uniqueItems": True},
        "rng_state": {"type": "object"},
        "candidates": {"type": "object", "required": ["kind", "data", "columns"], "properties": {
            "kind": {"enum": ["array", "dataframe"]},
            "codes": {"type": "boolean"},
            "data": {"type": "array", "items": {"type": "array"}},
            "index": {"type": ["array", "null"]},
            "columns": {"type": "array", "items": {
                "type": "object", "required": ["name", "kind", "log"],
                "properties": {"kind": {"enum": ["float", "integer", "bool", "categorical"]},
                               "log": {"type": "boolean"}, "levels": {"type": "array"}, "dtype": {"type": "string"},
                               "ordered": {"type": "boolean"}, "categorical": {"type": "boolean"}}}},
            "cat": {"type": "array", "items": {"type": "boolean"}}}},
        "settings": {"type": "object"},
    },
}


SPEC_KEYS = ("kind", "codes", "columns", "cat", "index")  # what spec_sha256 covers (all but the data)


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def spec_digest(spec: dict) -> str:
    """SHA-256 of the whole column spec: names, kinds, dtypes, log and categorical flags, levels
    and their order, the encoding (codes or one-hot) and the index labels."""
    return hashlib.sha256(_canonical({k: spec.get(k) for k in SPEC_KEYS}).encode()).hexdigest()


def check_round_trip(spec: dict, frame) -> None:
    """Refuse, before anything is written, candidates that a campaign file could not give back as they are."""
    what = [("index label", v) for v in spec["index"] or []]
    for col in spec["columns"]:
        what.append(("column name", col["name"]))
        what += [(f"level of column {col['name']!r}", v) for v in col.get("levels", [])]
    for kind, v in what:
        if not json_scalar(v):
            raise InputError(f"this campaign cannot be saved: the {kind} {v!r} (a {type(v).__name__}) would not come "
                             "back from the file as itself; campaign files keep str, int, float, bool or None labels, "
                             "names and levels (e.g. df.reset_index(drop=True), or flatten a MultiIndex)")
    if frame is not None:
        import pandas as pd

        for col in spec["columns"]:
            if col["dtype"] != "category" and pd.api.types.pandas_dtype(col["dtype"]) != frame[col["name"]].dtype:
                raise InputError(f"this campaign cannot be saved: column {col['name']!r} has dtype "
                                 f"{frame[col['name']].dtype}, which a campaign file cannot restore")


def spec_difference(mine: dict, theirs: dict, dtypes: bool) -> str:
    """Where two column specs differ ('' when they agree); ``dtypes=False`` ignores the dtypes."""
    def strip(col):
        return col if dtypes else {k: v for k, v in col.items() if k != "dtype"}

    for key in ("kind", "codes", "cat", "index"):
        if _canonical(mine[key]) != _canonical(theirs[key]):
            return f"their {key} differ ({_canonical(mine[key])[:120]} against {_canonical(theirs[key])[:120]})"
    if len(mine["columns"]) != len(theirs["columns"]):
        return f"{len(mine['columns'])} columns against {len(theirs['columns'])}"
    for a, b in zip(mine["columns"], theirs["columns"]):
        if _canonical(strip(a)) != _canonical(strip(b)):
            return f"column {b['name']!r}: {_canonical(strip(a))[:200]} against {_canonical(strip(b))[:200]}"
    return ""


def check_encoding(c: dict, codes: bool, name: str, where: str, legacy: bool) -> None:
    """A file saved with a proposer that reads categorical columns as level codes (an ICEE model with
    categorical inputs) cannot be loaded with one that sees them one-hot (``codes`` False), or the
    other way round: the encoded candidates would differ. Say so, instead of "another candidate set"."""
    has_cat = any(col["kind"] == "categorical" or col.get("categorical") for col in c["columns"])
    if legacy or not has_cat or c.get("codes") == codes:
        return
    saved = "reads categorical columns as level codes" if c.get("codes") else "sees categorical columns one-hot"
    now = "reads them as level codes" if codes else "sees them one-hot"
    raise CampaignFileError(f"{where} was saved with a proposer that {saved}, but {name} {now}, so the candidates "
                            "would be encoded differently; load it with a proposer of the same kind (e.g. the one it "
                            "was saved with: leave optimizer= out), or start a new campaign")


def decode_candidates(c: dict):
    if c["kind"] == "array":
        X = np.asarray(c["data"], dtype=np.float64)
        return X
    import pandas as pd

    names = [col["name"] for col in c["columns"]]
    df = pd.DataFrame(c["data"], columns=names)
    if c.get("index") is not None:
        if len(c["index"]) != len(df):
            raise InputError(f"index has {len(c['index'])} labels for {len(df)} rows")
        df.index = c["index"]
    for col in c["columns"]:
        name, kind, dtype = col["name"], col["kind"], col.get("dtype")
        if dtype == "category":
            df[name] = pd.Categorical(df[name], categories=col["levels"], ordered=col["ordered"])
        elif dtype is not None:  # as the column went in (str stays str, Int64 Int64, float32 float32)
            df[name] = df[name].astype(dtype)
        elif kind == "integer":  # version-2 files: no dtypes
            df[name] = df[name].astype(np.int64)
        elif kind == "bool":
            df[name] = df[name].astype(bool)
        elif kind == "float":
            df[name] = df[name].astype(np.float64)
        elif kind == "categorical" and "ordered" in col:
            df[name] = pd.Categorical(df[name], categories=col["levels"], ordered=col["ordered"])
    return df


def file_revision(path: Path) -> int | None:
    """The revision of the campaign file at ``path`` (None when there is none); a file that is
    not a campaign refuses the save."""
    if not path.exists():
        return None
    try:
        rev = json.loads(path.read_text()).get("revision")
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError, RecursionError):
        raise CampaignFileError(f"{path} exists and is not a readable campaign file; refusing to overwrite it") from None
    if isinstance(rev, bool) or not isinstance(rev, int):
        raise CampaignFileError(f"{path} exists and has no valid 'revision'; refusing to overwrite it")
    return rev


def _schema(version: int) -> dict:
    """:data:`CAMPAIGN_SCHEMA` as it reads files of ``version`` (2: before ``spec_sha256``)."""
    if version != 2:
        return CAMPAIGN_SCHEMA
    schema = copy.deepcopy(CAMPAIGN_SCHEMA)
    schema["required"].remove("spec_sha256")
    schema["properties"]["version"]["const"] = 2
    return schema


def _validator(version: int):
    """A schema validator whose "integer" is an int, never a float such as 1.0 (nor a bool): it names
    the field of the first error."""
    base = jsonschema.Draft202012Validator
    strict = jsonschema.validators.extend(base, type_checker=base.TYPE_CHECKER.redefine(
        "integer", lambda checker, v: type(v) is int))
    return strict(_schema(version))


def _const_as_enum(node):
    if isinstance(node, dict):
        return {("enum" if k == "const" else k): ([_const_as_enum(v)] if k == "const" else _const_as_enum(v))
                for k, v in node.items()}
    return [_const_as_enum(v) for v in node] if isinstance(node, list) else node


@functools.lru_cache(maxsize=None)
def _fast_validator(version: int):
    """The same schema compiled by fastjsonschema (40x faster on a 200k-trial file; its draft-04
    "integer" refuses 1.0 and booleans, as the strict validator does; ``const`` becomes a one-value ``enum``)."""
    schema = {**_const_as_enum(_schema(version)), "$schema": "http://json-schema.org/draft-04/schema#"}
    return fastjsonschema.compile(schema)


def _validate(data: dict, version: int, path) -> None:
    """Check ``data`` against the schema: the compiled validator decides, and a file it refuses is
    checked again by jsonschema, whose error names the field."""
    try:
        _fast_validator(version)(data)
        return
    except fastjsonschema.JsonSchemaException as e:
        fast_message = e.message
    try:
        _validator(version).validate(data)
    except jsonschema.ValidationError as e:
        field = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in e.absolute_path).lstrip(".") or "(top level)"
        raise CampaignFileError(f"{path}: field {field}: {e.message}"[:500]) from None
    raise CampaignFileError(f"{path}: {fast_message}"[:500])


def read_campaign_file(path) -> dict:
    """Parse and validate a campaign file against :data:`CAMPAIGN_SCHEMA` (the one place)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise CampaignFileError(f"{path} is not a readable campaign file: {type(e).__name__}: {e}"[:500]) from None
    if not isinstance(data, dict) or data.get("format") != FILE_FORMAT:
        raise CampaignFileError(f"{path} is not an icee-bo campaign file (expected format {FILE_FORMAT!r})")
    version = data.get("version")
    if type(version) is not int or version not in (2, FILE_VERSION):  # 2.0 or True is not a version
        raise CampaignFileError(f"{path} has campaign file version {version!r}; this icee-bo reads 2 and {FILE_VERSION}")
    if version == 2:
        warnings.warn(f"{path} is a version-2 campaign file: its column spec is not checked for edits; "
                      "saving it again writes version 3", UserWarning, stacklevel=3)
    try:
        _validate(data, version, path)
    except RecursionError:
        raise CampaignFileError(f"{path}: nested too deeply to be a campaign file") from None
    return data


def write_campaign_file(path: str | os.PathLike, make_data: Callable[[], dict], loaded: int | None,
                        overwrite: bool) -> int:
    """Write ``make_data()`` (with its ``revision`` set) to ``path``, atomically and under the lock
    ``<path>.lock``, and return the revision written.

    A crash mid-write leaves the previous file intact; a replaced file keeps its permissions, a
    new one gets the usual ones (the umask's).

    Args:
        loaded: the revision the caller loaded or last saved (None: none).
        overwrite: replace a file whose revision is not ``loaded``.

    Raises:
        CampaignFileError: the file holds another revision than ``loaded`` (and not ``overwrite``),
            is not a campaign file, or its lock cannot be taken within 60 s.
        InputError: the path cannot be written.
    """
    path = Path(path)
    try:
        with FileLock(str(path) + ".lock", timeout=60):
            current = file_revision(path)
            if current is not None and not overwrite and current != loaded:
                seen = "never loaded it" if loaded is None else f"loaded or saved revision {loaded}"
                raise CampaignFileError(f"{path} holds revision {current}, but this campaign {seen}: saving would "
                                        "drop someone else's tells; load it again (or pass overwrite=True)")
            data = make_data()
            data["revision"] = (current or 0) + 1
            _replace(path, data, keep_mode=current is not None)
            return data["revision"]
    except Timeout:
        raise CampaignFileError(f"{path}: could not take the lock {path}.lock within 60 s") from None
    except OSError as e:
        raise InputError(f"cannot save the campaign to {path}: {e.strerror or e}") from None


def _replace(path: Path, data: dict, keep_mode: bool) -> None:
    """Write ``data`` to a temporary file beside ``path`` and move it over ``path``."""
    # temporary files left by a writer killed mid-save (a live one would hold the lock)
    for stale in glob.glob(glob.escape(str(path)) + ".*.tmp"):
        Path(stale).unlink(missing_ok=True)
    tmp = path.parent / f"{path.name}.{uuid.uuid4().hex}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies, as to any new file
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(data, fh)
            fh.flush()
            os.fsync(fh.fileno())
        if keep_mode:  # keep the existing file's permissions
            os.chmod(tmp, stat.S_IMODE(os.stat(path).st_mode))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
