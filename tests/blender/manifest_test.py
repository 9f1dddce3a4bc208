#!/usr/bin/env python3
"""Validates blender/dragd3d_blender/blender_manifest.toml against Blender's extension manifest
schema 1.0.0 as its documentation states it (developer.blender.org/docs/features/extensions/
schema/1.0.0/ and the manual's "How to Create Extensions"). Blender >= 4.2, whose
`blender --command extension validate` would check it too, is not available here (Debian has
3.4.1), so the rules are written out below; each is a documented one.

    manifest_test.py MANIFEST [ZIP]    (ZIP: also check that the zip carries the manifest)
"""

import ast
import os
import re
import sys
import tomllib
import zipfile

REQUIRED = {"schema_version", "id", "version", "name", "tagline", "maintainer", "type",
            "blender_version_min", "license"}
OPTIONAL = {"website", "tags", "blender_version_max", "copyright", "platforms", "wheels", "permissions", "build"}
PERMISSIONS = {"files", "network", "clipboard", "camera", "microphone"}
PLATFORMS = {"windows-x64", "windows-arm64", "macos-x64", "macos-arm64", "linux-x64"}
# The add-on tags the manual lists (advanced/extensions/tags.html).
ADDON_TAGS = {"3D View", "Add Curve", "Add Mesh", "Animation", "Bake", "Camera", "Compositing", "Development",
              "Game Engine", "Geometry Nodes", "Grease Pencil", "Import-Export", "Lighting", "Material", "Modeling",
              "Mesh", "Node", "Object", "Paint", "Pipeline", "Physics", "Render", "Rigging", "Scene", "Sculpt",
              "Sequencer", "System", "Text Editor", "Tracking", "User Interface", "UV"}
SEMVER = re.compile(r"^(0|[1-9]\d*)\.(0|[1-9]\d*)\.(0|[1-9]\d*)(?:-[0-9A-Za-z.-]+)?(?:\+[0-9A-Za-z.-]+)?$")
BLENDER_VERSION = re.compile(r"^\d+\.\d+\.\d+$")


def validate(m):
    errors = []
    missing = REQUIRED - m.keys()
    if missing:
        errors.append(f"missing required fields: {sorted(missing)}")
    unknown = m.keys() - REQUIRED - OPTIONAL
    if unknown:
        errors.append(f"unknown fields: {sorted(unknown)}")
    for k in REQUIRED - {"license"}:
        if k in m and not (isinstance(m[k], str) and m[k].strip()):
            errors.append(f"{k}: expected a non-empty string")
    if m.get("schema_version") != "1.0.0":
        errors.append("schema_version: expected \"1.0.0\"")
    if not re.fullmatch(r"[a-z][a-z0-9_]*", str(m.get("id", ""))) or str(m.get("id", "")).endswith("_"):
        errors.append("id: a Python identifier of lowercase letters, digits and underscores")
    if not SEMVER.match(str(m.get("version", ""))):
        errors.append("version: expected semantic versioning (1.0.0)")
    tagline = str(m.get("tagline", ""))
    if len(tagline) > 64 or (tagline and not tagline[-1].isalnum()):
        errors.append("tagline: at most 64 characters, not ending in punctuation")
    if m.get("type") not in ("add-on", "theme"):
        errors.append("type: \"add-on\" or \"theme\"")
    for k in ("blender_version_min", "blender_version_max"):
        if k in m and not BLENDER_VERSION.match(str(m[k])):
            errors.append(f"{k}: expected X.Y.Z")
    if BLENDER_VERSION.match(str(m.get("blender_version_min", ""))):
        if tuple(int(x) for x in m["blender_version_min"].split(".")) < (4, 2, 0):
            errors.append("blender_version_min: extensions need at least 4.2.0")
    lic = m.get("license")
    if not (isinstance(lic, list) and lic and all(isinstance(x, str) and x.startswith("SPDX:") for x in lic)):
        errors.append("license: a list of \"SPDX:<identifier>\"")
    if "tags" in m and not (isinstance(m["tags"], list) and set(m["tags"]) <= ADDON_TAGS):
        errors.append(f"tags: unknown tags {sorted(set(m['tags']) - ADDON_TAGS)}")
    if "platforms" in m and not set(m["platforms"]) <= PLATFORMS:
        errors.append("platforms: unknown platform")
    if "website" in m and not str(m["website"]).startswith(("http://", "https://")):
        errors.append("website: expected a URL")
    perms = m.get("permissions", {})
    if not isinstance(perms, dict):
        errors.append("permissions: a table of permission = \"reason\"")
    else:
        for k, reason in perms.items():
            if k not in PERMISSIONS:
                errors.append(f"permissions.{k}: unknown permission")
            if not (isinstance(reason, str) and 0 < len(reason) <= 64 and reason[-1].isalnum()):
                errors.append(f"permissions.{k}: a reason of at most 64 characters, not ending in punctuation")
    build = m.get("build", {})
    if not isinstance(build, dict) or not set(build) <= {"paths", "paths_exclude_pattern"}:
        errors.append("build: only paths or paths_exclude_pattern")
    return errors


def main():
    path = sys.argv[1]
    with open(path, "rb") as f:
        m = tomllib.load(f)
    errors = validate(m)
    # The rules must be able to fail: a manifest broken in each documented way is refused.
    broken = [dict(m, tagline=m["tagline"] + "."), {k: v for k, v in m.items() if k != "maintainer"},
              dict(m, blender_version_min="3.4.0"), dict(m, license=["GPL"]), dict(m, version="1.0"),
              dict(m, permissions={"network": "x."}), dict(m, permissions={"internet": "Talk"}),
              dict(m, id="DragD3D"), dict(m, tags=["Meshes"]), dict(m, extra="x")]
    for b in broken:
        if not validate(b):
            errors.append(f"the validator accepted a broken manifest: {b}")
    # Blender 3.x reads bl_info instead: the two must describe the same add-on.
    init = os.path.join(os.path.dirname(os.path.abspath(path)), "__init__.py")
    tree = ast.parse(open(init).read())
    bl_info = next(ast.literal_eval(n.value) for n in tree.body
                   if isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "bl_info" for t in n.targets))
    if ".".join(str(v) for v in bl_info["version"]) != m["version"]:
        errors.append(f"bl_info version {bl_info['version']} is not the manifest's {m['version']}")
    if bl_info["name"] != m["name"]:
        errors.append(f"bl_info name {bl_info['name']!r} is not the manifest's {m['name']!r}")
    if os.path.basename(os.path.dirname(os.path.abspath(path))) != m["id"]:
        errors.append(f"id {m['id']!r} is not the package folder's name")
    if len(sys.argv) > 2:
        with zipfile.ZipFile(sys.argv[2]) as z:
            names = set(z.namelist())
        for need in ("dragd3d_blender/__init__.py", "dragd3d_blender/blender_manifest.toml"):
            if need not in names:
                errors.append(f"{sys.argv[2]}: no {need}")
        if any("__pycache__" in n for n in names):
            errors.append(f"{sys.argv[2]}: holds __pycache__")
    for e in errors:
        print(f"{path}: {e}")
    if not errors:
        print(f"{path}: valid extension manifest (schema 1.0.0): id {m['id']} {m['version']}")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
