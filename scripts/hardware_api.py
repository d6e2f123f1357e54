#!/usr/bin/env python3
"""Write the API of the real hardware libraries (classes, method signatures, instance attributes, status
and parameter keys) to ``tests/fakes/hardware_api.json``, which ``tests/test_robot_conformance.py`` checks
our backends and fakes against without network.

    pip download --no-deps hello-robot-stretch-body==0.7.31 record3d==1.4.1 -d /tmp/wheels
    python scripts/hardware_api.py /tmp/wheels

``stretch_body`` is read from its source without importing it (its imports pull open3d, pyrealsense2 and
more): each class's own methods with their parameters, the ``self.X`` attributes its methods assign, the
keys of its ``self.status`` dict, and its base classes (whose members it inherits); the parameter keys are every string key of
the dicts in ``robot_params*.py``. ``record3d`` is a compiled module, so it is imported from the wheel
(it needs the wheel's Python version) and read from its pybind11 signatures.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import json
import re
import sys
import tempfile
import zipfile
from pathlib import Path

OUT = Path(__file__).resolve().parent.parent / "tests" / "fakes" / "hardware_api.json"
WHEELS = {"stretch_body": "hello_robot_stretch_body-0.7.31-*.whl", "record3d": "record3d-1.4.1-*.whl"}


# ---------------------------------------------------------------- stretch_body (source, no import)


# A parameter is one string: ``name`` (positional or keyword), ``name=`` (with a default), ``/name`` (positional
# only), ``*name``, ``**name``, ``kw:name`` / ``kw:name=`` (keyword only).


def _params(args: ast.arguments) -> list[str]:
    out = []
    positional = [*args.posonlyargs, *args.args]
    defaults = [None] * (len(positional) - len(args.defaults)) + list(args.defaults)
    for i, (arg, default) in enumerate(zip(positional, defaults, strict=True)):
        out.append(("/" if i < len(args.posonlyargs) else "") + arg.arg + ("=" if default is not None else ""))
    if args.vararg:
        out.append("*" + args.vararg.arg)
    for arg, default in zip(args.kwonlyargs, args.kw_defaults, strict=True):
        out.append("kw:" + arg.arg + ("=" if default is not None else ""))
    if args.kwarg:
        out.append("**" + args.kwarg.arg)
    return out


def _self_targets(node: ast.AST) -> list[ast.expr]:
    if isinstance(node, ast.Assign):
        return list(node.targets)
    if isinstance(node, (ast.AnnAssign, ast.AugAssign)):
        return [node.target]
    return []


def _flatten(target: ast.expr) -> list[ast.expr]:
    if isinstance(target, (ast.Tuple, ast.List)):
        return [t for e in target.elts for t in _flatten(e)]
    return [target]


def _is_self_status(node: ast.expr) -> bool:
    return (isinstance(node, ast.Attribute) and node.attr == "status" and isinstance(node.value, ast.Name)
            and node.value.id == "self")  # fmt: skip


def _read_class(cls: ast.ClassDef, module: str) -> dict:
    methods, attributes, status = {}, set(), set()
    for item in cls.body:
        if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)):
            methods[item.name] = _params(item.args)
        for node in ast.walk(item):
            for target in (t for raw in _self_targets(node) for t in _flatten(raw)):
                if (
                    isinstance(target, ast.Attribute)
                    and isinstance(target.value, ast.Name)
                    and target.value.id == "self"
                ):
                    attributes.add(target.attr)
                if isinstance(target, ast.Subscript) and _is_self_status(target.value):
                    key = target.slice
                    if isinstance(key, ast.Constant) and isinstance(key.value, str):
                        status.add(key.value)
            if isinstance(node, ast.Assign) and any(_is_self_status(t) for t in node.targets):
                if isinstance(node.value, ast.Dict):
                    status |= {
                        k.value for k in node.value.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)
                    }
    bases = [b.id if isinstance(b, ast.Name) else ast.unparse(b) for b in cls.bases]
    return {"module": module, "bases": bases, "methods": methods, "attributes": sorted(attributes),
            "status_keys": sorted(status)}  # fmt: skip


def read_stretch_body(root: Path) -> dict:
    classes: dict[str, dict] = {}
    param_keys: set[str] = set()
    for path in sorted((root / "stretch_body").glob("*.py")):
        module = f"stretch_body.{path.stem}"
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in tree.body:
            if isinstance(node, ast.ClassDef):
                classes[f"{module}.{node.name}"] = _read_class(node, module)
        if path.stem.startswith("robot_params"):
            for node in ast.walk(tree):
                if isinstance(node, ast.Dict):
                    param_keys |= {
                        k.value for k in node.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)
                    }
    by_name = {}
    for qualname in classes:
        by_name.setdefault(qualname.rsplit(".", 1)[1], qualname)
    for cls in classes.values():  # bases resolved by name inside the package; others (Thread, object) dropped
        cls["bases"] = [by_name[b.rsplit(".", 1)[-1]] for b in cls["bases"] if b.rsplit(".", 1)[-1] in by_name]
    return {"classes": classes, "param_keys": sorted(param_keys)}


# ---------------------------------------------------------------- record3d (compiled: import, read pybind11 signatures)

_SIGNATURE = re.compile(r"^\s*(\w+)\((.*?)\)\s*->")


def _pybind_params(doc: str) -> list[str]:
    """``connect(self: record3d.Record3DStream, arg0: record3d.DeviceInfo) -> bool`` -> ``["self", "arg0"]``."""
    match = _SIGNATURE.match(doc or "")
    if not match:
        return []
    params = []
    for part in filter(None, (p.strip() for p in match.group(2).split(","))):
        name, _, rest = part.partition(":")
        params.append(name.strip() + ("=" if "=" in rest else ""))
    return params


def read_record3d(module) -> dict:
    classes = {}
    for name in dir(module):
        cls = getattr(module, name)
        if not isinstance(cls, type):
            continue
        methods, attributes = {}, []
        for attr, value in vars(cls).items():
            if attr.startswith("_"):
                continue
            if isinstance(value, property):
                attributes.append(attr)
            elif isinstance(value, staticmethod):
                methods[attr] = _pybind_params(value.__func__.__doc__)
            elif callable(value):
                methods[attr] = _pybind_params(value.__doc__)
            else:
                attributes.append(attr)
        init = vars(cls).get("__init__")
        if init is not None and _SIGNATURE.match(init.__doc__ or ""):
            methods["__init__"] = _pybind_params(init.__doc__)
        classes[f"record3d.{name}"] = {"module": "record3d", "bases": [], "methods": methods,
                                       "attributes": sorted(attributes), "status_keys": []}  # fmt: skip
    return {"classes": classes, "param_keys": []}


def _dump(api: dict) -> str:
    """JSON with one class a line, so that a new library version shows as a readable diff."""
    lines = ["{"]
    for i, (package, info) in enumerate(sorted(api.items())):
        lines.append(f"{json.dumps(package)}: {{")
        lines.append(f'"wheel": {json.dumps(info["wheel"])}, "param_keys": {json.dumps(info["param_keys"])},')
        lines.append('"classes": {')
        classes = sorted(info["classes"].items())
        for j, (name, cls) in enumerate(classes):
            lines.append(f"{json.dumps(name)}: {json.dumps(cls, sort_keys=True)}{',' if j < len(classes) - 1 else ''}")
        lines.append("}}" + ("," if i < len(api) - 1 else ""))
    lines.append("}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("wheels", type=Path, help="folder holding the two wheels (pip download --no-deps ...)")
    p.add_argument("--out", type=Path, default=OUT, help=f"JSON to write (default {OUT})")
    args = p.parse_args(argv)
    api = {}
    with tempfile.TemporaryDirectory() as tmp:
        for package, pattern in WHEELS.items():
            found = sorted(args.wheels.glob(pattern))
            if not found:
                print(f"{args.wheels}: no wheel matching {pattern}", file=sys.stderr)
                return 2
            root = Path(tmp) / package
            with zipfile.ZipFile(found[0]) as wheel:
                wheel.extractall(root)
            if package == "stretch_body":
                api[package] = {"wheel": found[0].name, **read_stretch_body(root)}
            else:
                sys.path.insert(0, str(root))
                try:
                    module = importlib.import_module(package)
                except ImportError as e:
                    print(f"{found[0].name}: cannot import it with this Python ({e})", file=sys.stderr)
                    return 2
                api[package] = {"wheel": found[0].name, **read_record3d(module)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = args.out.with_suffix(".tmp")
    tmp_out.write_text(_dump(api))
    tmp_out.replace(args.out)
    counts = ", ".join(f"{k}: {len(v['classes'])} classes" for k, v in api.items())
    print(f"{args.out}: {counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
